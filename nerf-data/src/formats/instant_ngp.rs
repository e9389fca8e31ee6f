//! instant-ngp scenes: one `transforms.json` with intrinsics at the top level or per frame.
//!
//! - Intrinsics: `fl_x`/`fl_y`/`cx`/`cy`/`w`/`h` (per frame first, then top level); missing
//!   focal lengths come from `camera_angle_x`/`camera_angle_y`; missing `w`/`h` from the
//!   image; `cx`/`cy` default to the image centre. Lens distortion `k1 k2 p1 p2` is applied
//!   to the rays (undistorted per pixel); other models (`k3`, fisheye) are refused.
//! - Poses: camera-to-world, OpenGL convention (as instant-ngp's files are); world
//!   coordinates are kept as in the file.
//! - Scene box: instant-ngp maps file coordinates `p` to `[p_y, p_z, p_x]·scale + offset` and
//!   its unit cube, grown by `aabb_scale`, to the scene; here that box is expressed back in file
//!   coordinates (defaults `scale = 0.33`, `offset = 0.5` as in instant-ngp).
//! - `near` = 0.05/scale·0.33 … `far` = the farthest box corner from any camera.
//! - Split rule: frame `i` of the file (0-based, counting missing ones) is **val** (and test)
//!   when `i % holdout_every == 0` (default 8), else train.

use std::path::{Path, PathBuf};

use serde::Deserialize;

use super::blender::{check_missing, image_path, read_json};
use crate::byte_image::ByteImage;
use crate::camera::{Camera, Distortion};
use crate::data_section::DataSection;
use crate::error::DataError;
use crate::scene::parse_transform;
use crate::scene::{Aabb, Frame, SceneSplit, SourceTransform, Split};

#[derive(Deserialize, Default, Clone)]
struct Intrinsics {
    camera_angle_x: Option<f64>,
    camera_angle_y: Option<f64>,
    fl_x: Option<f64>,
    fl_y: Option<f64>,
    cx: Option<f64>,
    cy: Option<f64>,
    w: Option<f64>,
    h: Option<f64>,
    k1: Option<f64>,
    k2: Option<f64>,
    k3: Option<f64>,
    p1: Option<f64>,
    p2: Option<f64>,
    is_fisheye: Option<bool>,
}

impl Intrinsics {
    fn or(&self, top: &Intrinsics) -> Intrinsics {
        macro_rules! pick { ($($f:ident),*) => { Intrinsics { $($f: self.$f.or(top.$f)),* } } }
        pick!(camera_angle_x, camera_angle_y, fl_x, fl_y, cx, cy, w, h, k1, k2, k3, p1, p2, is_fisheye)
    }
}

#[derive(Deserialize)]
struct TransformsJson {
    #[serde(flatten)]
    intrinsics: Intrinsics,
    aabb_scale: Option<f64>,
    scale: Option<f64>,
    offset: Option<[f64; 3]>,
    frames: Vec<FrameJson>,
}

#[derive(Deserialize)]
struct FrameJson {
    file_path: String,
    transform_matrix: serde_json::Value,
    #[serde(flatten)]
    intrinsics: Intrinsics,
}

fn camera_for(
    k: &Intrinsics,
    image: &ByteImage,
    c2w: [[f32; 4]; 3],
    json: &Path,
    frame: &str,
    downscale: usize,
) -> Result<Camera, DataError> {
    let bad = |message: String| DataError::BadKey {
        path: json.to_path_buf(),
        message: format!("frame `{frame}`: {message}"),
    };
    if k.is_fisheye == Some(true) || k.k3.is_some_and(|v| v != 0.0) {
        return Err(bad("fisheye or k3 distortion is not supported (only k1 k2 p1 p2)".into()));
    }
    let s = downscale.max(1) as f64;
    let w = k.w.unwrap_or(image.width as f64 * s);
    let h = k.h.unwrap_or(image.height as f64 * s);
    let fl_x = match (k.fl_x, k.camera_angle_x) {
        (Some(f), _) => f,
        (None, Some(a)) => 0.5 * w / (0.5 * a).tan(),
        (None, None) => return Err(bad("no focal length (fl_x or camera_angle_x)".into())),
    };
    let fl_y = match (k.fl_y, k.camera_angle_y) {
        (Some(f), _) => f,
        (None, Some(a)) => 0.5 * h / (0.5 * a).tan(),
        (None, None) => fl_x,
    };
    let cx = k.cx.unwrap_or(w / 2.0);
    let cy = k.cy.unwrap_or(h / 2.0);
    for (name, v) in [("fl_x", fl_x), ("fl_y", fl_y), ("cx", cx), ("cy", cy), ("w", w), ("h", h)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(bad(format!("{name} = {v} must be finite and positive")));
        }
    }
    // The file's intrinsics describe the full-size image; scale them to the loaded size.
    let (sx, sy) = (image.width as f64 / w, image.height as f64 / h);
    let distortion = [k.k1, k.k2, k.p1, k.p2].iter().any(|v| v.is_some_and(|x| x != 0.0)).then(|| Distortion {
        k1: k.k1.unwrap_or(0.0) as f32,
        k2: k.k2.unwrap_or(0.0) as f32,
        p1: k.p1.unwrap_or(0.0) as f32,
        p2: k.p2.unwrap_or(0.0) as f32,
    });
    Ok(Camera::scaled([fl_x, fl_y, cx, cy], (sx, sy), (image.width, image.height), c2w, distortion))
}

/// Loads one split of an instant-ngp scene (`path` is the folder or its `transforms.json`).
pub fn load_instant_ngp(path: &Path, split: Split, options: &DataSection) -> Result<SceneSplit, DataError> {
    let json = if path.is_dir() { path.join("transforms.json") } else { path.to_path_buf() };
    let root = json.parent().unwrap_or(Path::new(".")).to_path_buf();
    let parsed: TransformsJson = read_json(&json)?;
    let every = options.holdout_every.max(1);
    let wanted: Vec<usize> = (0..parsed.frames.len()).filter(|i| (i % every == 0) == (split != Split::Train)).collect();
    // Missing images are checked over the whole file, so the error names all of them.
    let listed: Vec<(String, PathBuf)> =
        parsed.frames.iter().map(|f| (f.file_path.clone(), image_path(&root, &f.file_path, "png"))).collect();
    let mut warnings = Vec::new();
    let present = check_missing(&json, &listed, options, &mut warnings)?;
    let mut frames = Vec::new();
    for &i in &wanted {
        if !present[i] {
            continue;
        }
        let (name, file) = &listed[i];
        let f = &parsed.frames[i];
        let c2w = parse_transform(&f.transform_matrix, &json, name)?;
        let image = super::read_frame_image(file, options.downscale)?;
        let camera = camera_for(&f.intrinsics.or(&parsed.intrinsics), &image, c2w, &json, name, options.downscale)?;
        frames.push(Frame { name: name.clone(), camera, image });
    }
    let scale = parsed.scale.unwrap_or(0.33);
    let offset = parsed.offset.unwrap_or([0.5; 3]);
    let aabb_scale = parsed.aabb_scale.unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0 && aabb_scale.is_finite() && aabb_scale > 0.0) {
        return Err(DataError::BadKey {
            path: json,
            message: format!("scale = {scale} and aabb_scale = {aabb_scale} must be positive"),
        });
    }
    // ngp = [p_y, p_z, p_x]·scale + offset; its box centre 0.5 in file coordinates:
    let centre = [(0.5 - offset[2]) / scale, (0.5 - offset[0]) / scale, (0.5 - offset[1]) / scale];
    let half = 0.5 * aabb_scale / scale;
    let scene_box = Aabb { min: centre.map(|c| (c - half) as f32), max: centre.map(|c| (c + half) as f32) };
    let far = frames
        .iter()
        .map(|f| {
            let c = f.camera.centre();
            let corner = |k: usize| (c[k] - scene_box.min[k]).abs().max((c[k] - scene_box.max[k]).abs());
            (corner(0).powi(2) + corner(1).powi(2) + corner(2).powi(2)).sqrt()
        })
        .fold(0.0f32, f32::max);
    let scene = SceneSplit {
        source: json,
        split,
        frames,
        near: (0.05 / scale * 0.33) as f32,
        far: far.max(1e-3),
        scene_box,
        background: options.background_color(),
        ndc: None,
        warnings,
        to_source: SourceTransform::IDENTITY,
        points: Vec::new(),
    };
    scene.check()?;
    Ok(scene)
}
