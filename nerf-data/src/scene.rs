//! Posed-image scenes as every loader returns them.
//!
//! World frame: the loaders keep each format's world coordinates in the OpenGL convention of
//! [`Camera`] (LLFF's `[down, right, back]` is converted; LLFF is also recentred and rescaled,
//! see `llff`). `near`/`far` are depths along each camera's optical axis.

use std::path::PathBuf;

use serde::{Deserialize, Serialize};

use crate::byte_image::ByteImage;
use crate::camera::Camera;

/// Which part of a scene (`"train"`, `"val"`, `"test"`: its `Display` and
/// [`config_value`](crate::names::config_value) spelling).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Split {
    Train,
    Val,
    Test,
}

crate::display_as_config_name!(Split);

/// An axis-aligned box.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Aabb {
    pub min: [f32; 3],
    pub max: [f32; 3],
}

impl Aabb {
    /// The cube `[−h, h]³`.
    pub fn cube(half: f32) -> Self {
        Self { min: [-half; 3], max: [half; 3] }
    }

    /// The smallest box holding `points`.
    pub fn around(points: impl IntoIterator<Item = [f32; 3]>) -> Option<Self> {
        let mut it = points.into_iter();
        let first = it.next()?;
        let mut b = Self { min: first, max: first };
        for p in it {
            for k in 0..3 {
                b.min[k] = b.min[k].min(p[k]);
                b.max[k] = b.max[k].max(p[k]);
            }
        }
        Some(b)
    }
}

/// One posed image.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// The image file as the scene names it (for error messages and eval's per-image JSON).
    pub name: String,
    pub camera: Camera,
    pub image: ByteImage,
}

/// Forward-facing scenes: rays are mapped to normalised device coordinates (NeRF appendix C)
/// with these parameters, and then sampled for `t ∈ [0, 1]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NdcSpace {
    pub fx: f32,
    pub fy: f32,
    pub width: usize,
    pub height: usize,
    pub near: f32,
    /// The scene's depth bounds in the (rescaled) world, before NDC: for render paths.
    pub depth_bounds: (f32, f32),
}

/// One split of a scene, ready for ray batching.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneSplit {
    /// The file or folder it came from.
    pub source: PathBuf,
    pub split: Split,
    pub frames: Vec<Frame>,
    /// Sampling range along rays (in NDC: 0 and 1).
    pub near: f32,
    pub far: f32,
    /// Where the scene lives (world coordinates, or NDC's `[−1, 1]³`).
    pub scene_box: Aabb,
    /// Colour transparent pixels are composited on.
    pub background: [f32; 3],
    pub ndc: Option<NdcSpace>,
    /// Non-fatal problems (for example skipped frames), for the caller to report.
    pub warnings: Vec<String>,
}

impl SceneSplit {
    /// Number of pixels (rays) in the split.
    pub fn num_rays(&self) -> usize {
        self.frames.iter().map(|f| f.image.len()).sum()
    }

    /// Bytes the images take in memory (rays are generated per batch, never stored).
    pub fn memory_bytes(&self) -> usize {
        self.frames.iter().map(|f| f.image.data.len()).sum::<usize>() + self.frames.len() * std::mem::size_of::<Frame>()
    }

    /// The box around the camera centres.
    pub fn camera_bounds(&self) -> Option<Aabb> {
        Aabb::around(self.frames.iter().map(|f| f.camera.centre()))
    }

    /// Checks the split is not empty, every frame has the first frame's size, every camera
    /// can make rays ([`Camera::problem`]) and `near < far`.
    pub(crate) fn check(&self) -> Result<(), crate::error::DataError> {
        if !(self.near.is_finite() && self.near >= 0.0 && self.far > self.near) {
            return Err(crate::error::DataError::BadKey {
                path: self.source.clone(),
                message: format!(
                    "the {} split's depth range near {} .. far {} is empty",
                    self.split, self.near, self.far
                ),
            });
        }
        if let Some((f, why)) = self.frames.iter().find_map(|f| f.camera.problem().map(|why| (f, why))) {
            return Err(crate::error::DataError::BadCamera {
                path: self.source.clone(),
                frame: f.name.clone(),
                reason: why,
            });
        }
        let Some(first) = self.frames.first() else {
            return Err(crate::error::DataError::EmptySplit {
                path: self.source.clone(),
                split: self.split.to_string(),
            });
        };
        for f in &self.frames {
            if (f.image.width, f.image.height) != (first.image.width, first.image.height) {
                return Err(crate::error::DataError::MixedSizes {
                    path: self.source.clone(),
                    frame: f.name.clone(),
                    want_w: first.image.width,
                    want_h: first.image.height,
                    got_w: f.image.width,
                    got_h: f.image.height,
                });
            }
        }
        Ok(())
    }
}

/// Reads a transform matrix (4×4 rows, or 3×4) from JSON, checking size and finiteness.
pub(crate) fn parse_transform(
    value: &serde_json::Value,
    path: &std::path::Path,
    frame: &str,
) -> Result<[[f32; 4]; 3], crate::error::DataError> {
    let bad = |reason: String| crate::error::DataError::BadTransform {
        path: path.to_path_buf(),
        frame: frame.to_owned(),
        reason,
    };
    let rows = value.as_array().ok_or_else(|| bad("is not an array of rows".into()))?;
    if rows.len() != 4 && rows.len() != 3 {
        return Err(bad(format!("has {} rows, expected 4", rows.len())));
    }
    if let Some(bottom) = rows.get(3) {
        let values: Vec<f64> =
            bottom.as_array().map(|r| r.iter().filter_map(serde_json::Value::as_f64).collect()).unwrap_or_default();
        if values.len() != 4 || values.iter().zip([0.0, 0.0, 0.0, 1.0]).any(|(v, w)| (v - w).abs() > 1e-6) {
            return Err(bad(format!("has bottom row {bottom}, not [0, 0, 0, 1]: not a rigid pose")));
        }
    }
    let mut m = [[0f32; 4]; 3];
    for (r, row) in rows.iter().enumerate() {
        let row = row.as_array().ok_or_else(|| bad(format!("row {r} is not an array")))?;
        if row.len() != 4 {
            return Err(bad(format!("row {r} has {} entries, expected 4", row.len())));
        }
        for (c, v) in row.iter().enumerate() {
            let x = v.as_f64().ok_or_else(|| bad(format!("entry [{r}][{c}] is not a number")))?;
            if !x.is_finite() {
                return Err(bad(format!("entry [{r}][{c}] is not finite")));
            }
            if r < 3 {
                m[r][c] = x as f32;
            }
        }
    }
    Ok(m)
}
