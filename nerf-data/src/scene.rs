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

    /// The box's centre.
    pub fn centre(&self) -> [f32; 3] {
        std::array::from_fn(|k| 0.5 * (self.min[k] + self.max[k]))
    }
}

/// The similarity that takes a loader's world coordinates back to the frame the scene's poses
/// are given in (`p_source = scale · (R·p + t)`): identity for Blender, instant-ngp and the
/// procedural scene, which keep the file's coordinates; LLFF's recentring and rescaling
/// undone (see `llff`). Exports use it so that meshes line up with the cameras in other tools.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SourceTransform {
    pub rotation: [[f32; 3]; 3],
    pub translation: [f32; 3],
    pub scale: f32,
}

impl SourceTransform {
    /// The loader kept the file's coordinates.
    pub const IDENTITY: Self =
        Self { rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], translation: [0.0; 3], scale: 1.0 };

    /// `p` in the source frame.
    pub fn apply(&self, p: [f32; 3]) -> [f32; 3] {
        let r = &self.rotation;
        [0, 1, 2].map(|i| self.scale * (r[i][0] * p[0] + r[i][1] * p[1] + r[i][2] * p[2] + self.translation[i]))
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

impl NdcSpace {
    /// A world point (in the frame of the reference camera at the origin, looking down −z) in
    /// NDC: `(−fx/(W/2)·x/z, −fy/(H/2)·y/z, 1 + 2·near/z)`, the map `ndc_rays` applies to rays.
    pub fn from_world(&self, p: [f32; 3]) -> [f32; 3] {
        let (w2, h2) = (self.width as f32 / 2.0, self.height as f32 / 2.0);
        [-self.fx / w2 * p[0] / p[2], -self.fy / h2 * p[1] / p[2], 1.0 + 2.0 * self.near / p[2]]
    }

    /// The inverse of [`from_world`](Self::from_world), for NDC depths `z < 1` (in front of the
    /// camera, closer than infinity).
    pub fn to_world(&self, q: [f32; 3]) -> [f32; 3] {
        let (w2, h2) = (self.width as f32 / 2.0, self.height as f32 / 2.0);
        let z = 2.0 * self.near / (q[2] - 1.0);
        [-q[0] * z * w2 / self.fx, -q[1] * z * h2 / self.fy, z]
    }

    /// LLFF's focus depth for render paths (`render_path_spiral` in the NeRF code): the
    /// harmonic blend `1 / (0.25/close + 0.75/inf)` of 0.9 × the nearest depth bound and 5 ×
    /// the farthest.
    pub fn focus_depth(&self) -> f32 {
        let (close, inf) = (self.depth_bounds.0 * 0.9, self.depth_bounds.1 * 5.0);
        1.0 / (0.25 / close + 0.75 / inf)
    }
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
    /// From these world coordinates (before NDC) back to the file's own frame.
    pub to_source: SourceTransform,
    /// Sparse points the capture came with (COLMAP's `points3D`), in world coordinates; empty
    /// for the other formats. For pictures and diagnostics.
    pub points: Vec<[f32; 3]>,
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ndc_points_map_back_to_the_world_and_agree_with_ndc_rays() {
        let ndc = NdcSpace { fx: 40.0, fy: 38.0, width: 64, height: 48, near: 1.0, depth_bounds: (1.0, 9.0) };
        for p in [[0.3f32, -0.2, -1.5], [-2.0, 1.0, -7.0], [0.0, 0.0, -1.0]] {
            let q = ndc.from_world(p);
            let back = ndc.to_world(q);
            assert!((0..3).all(|k| (back[k] - p[k]).abs() < 1e-5 * p[k].abs().max(1.0)), "{p:?} -> {back:?}");
            // The NDC ray of a ray through `p` starts at `p`'s NDC image when `p` is on the
            // near plane, and passes through it otherwise.
            let o = [0.1f32, 0.05, 0.0];
            let d = [p[0] - o[0], p[1] - o[1], p[2] - o[2]];
            let r = crate::camera::ndc_rays(
                &crate::camera::Rays { origins: o.to_vec(), directions: d.to_vec() },
                ndc.fx,
                ndc.fy,
                ndc.width,
                ndc.height,
                ndc.near,
            );
            let t = (q[2] - r.origins[2]) / r.directions[2];
            for k in 0..2 {
                assert!((r.origins[k] + t * r.directions[k] - q[k]).abs() < 1e-4, "{p:?}: axis {k}");
            }
        }
    }

    #[test]
    fn source_transform_is_scale_after_rigid_motion() {
        let t = SourceTransform {
            rotation: [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]],
            translation: [1.0, 2.0, 3.0],
            scale: 2.0,
        };
        assert_eq!(t.apply([1.0, 0.0, 0.0]), [2.0, 6.0, 6.0]);
        assert_eq!(SourceTransform::IDENTITY.apply([0.5, -1.0, 2.0]), [0.5, -1.0, 2.0]);
    }
}
