//! NeRF-synthetic ("Blender") scenes: `transforms_{train,val,test}.json` with `camera_angle_x`
//! and frames `{file_path, transform_matrix}`; RGBA PNGs with straight alpha.
//!
//! Conventions: `file_path` is relative to the scene folder, `.png` appended when it has no
//! extension; poses are camera-to-world in the OpenGL convention already; `near = 2`,
//! `far = 6` and the scene box `[−1.5, 1.5]³` as in the NeRF paper. Loading one split reads only
//! that split's JSON and images.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use crate::camera::Camera;
use crate::data_section::DataSection;
use crate::error::DataError;
use crate::scene::parse_transform;
use crate::scene::{Aabb, Frame, SceneSplit, SourceTransform, Split};

#[derive(Deserialize)]
struct TransformsJson {
    camera_angle_x: f64,
    frames: Vec<FrameJson>,
}

#[derive(Deserialize)]
struct FrameJson {
    file_path: String,
    transform_matrix: serde_json::Value,
}

/// The image file a `file_path` names.
pub(crate) fn image_path(root: &Path, file_path: &str, default_ext: &str) -> PathBuf {
    let p = root.join(file_path.trim_start_matches("./"));
    if p.extension().is_some() { p } else { p.with_extension(default_ext) }
}

pub(crate) fn read_json<T: for<'de> Deserialize<'de>>(path: &Path) -> Result<T, DataError> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DataError::NotFound { path: path.to_path_buf() });
        }
        Err(source) => return Err(DataError::Io { path: path.to_path_buf(), source }),
    };
    serde_json::from_str(&text).map_err(|e| DataError::Json { path: path.to_path_buf(), message: e.to_string() })
}

/// The frames whose images are missing, or an error listing them.
pub(crate) fn check_missing(
    json: &Path,
    listed: &[(String, PathBuf)],
    options: &DataSection,
    warnings: &mut Vec<String>,
) -> Result<Vec<bool>, DataError> {
    let present: Vec<bool> = listed.iter().map(|(_, p)| p.is_file()).collect();
    let missing: Vec<String> =
        listed.iter().zip(&present).filter(|(_, ok)| !**ok).map(|((name, _), _)| name.clone()).collect();
    if !missing.is_empty() {
        if !options.skip_missing {
            return Err(DataError::MissingImages {
                path: json.to_path_buf(),
                total: listed.len(),
                missing,
                hint: " (set data.skip_missing = true to train on the frames that exist)".into(),
            });
        }
        warnings.push(format!(
            "{}: skipped {} of {} frames with no image file: {}",
            json.display(),
            missing.len(),
            listed.len(),
            missing.join(", ")
        ));
    }
    Ok(present)
}

/// Loads one split of a Blender scene.
pub fn load_blender(root: &Path, split: Split, options: &DataSection) -> Result<SceneSplit, DataError> {
    let json = root.join(format!("transforms_{split}.json"));
    let parsed: TransformsJson = read_json(&json)?;
    if !(parsed.camera_angle_x.is_finite()
        && parsed.camera_angle_x > 0.0
        && parsed.camera_angle_x < std::f64::consts::PI)
    {
        return Err(DataError::BadKey {
            path: json,
            message: format!("camera_angle_x = {} is not an angle in (0, π)", parsed.camera_angle_x),
        });
    }
    let listed: Vec<(String, PathBuf)> =
        parsed.frames.iter().map(|f| (f.file_path.clone(), image_path(root, &f.file_path, "png"))).collect();
    let mut warnings = Vec::new();
    let present = check_missing(&json, &listed, options, &mut warnings)?;
    let mut frames = Vec::new();
    for ((f, (name, path)), ok) in parsed.frames.iter().zip(&listed).zip(present) {
        if !ok {
            continue;
        }
        let c2w = parse_transform(&f.transform_matrix, &json, name)?;
        let image = super::read_frame_image(path, options.downscale)?;
        let camera = Camera::from_fov(image.width, image.height, parsed.camera_angle_x as f32, c2w);
        frames.push(Frame { name: name.clone(), camera, image });
    }
    let scene = SceneSplit {
        source: json,
        split,
        frames,
        near: 2.0,
        far: 6.0,
        scene_box: Aabb::cube(1.5),
        background: options.background_color(),
        ndc: None,
        warnings,
        to_source: SourceTransform::IDENTITY,
        points: Vec::new(),
    };
    scene.check()?;
    Ok(scene)
}
