//! Writes COLMAP models of scenes whose poses are known (no COLMAP capture is shipped): each
//! frame's OpenGL camera-to-world pose becomes COLMAP's world-to-camera quaternion and
//! translation in OpenCV axes, each distinct set of intrinsics a camera, and given 3D points
//! are projected into every image that sees them (OpenCV's model, written out here rather than
//! taken from the loader) to make the keypoints and tracks.

use std::collections::BTreeMap;
use std::path::Path;

use nerf_data::formats::blender::load_blender;
use nerf_data::formats::colmap::model::{
    CameraModel, ColmapCamera, ColmapImage, ColmapModel, ColmapPoint, matrix_to_quaternion,
};
use nerf_data::{Camera, DataError, DataSection, Split};

/// World-to-camera `(R, t)` in OpenCV axes of an OpenGL camera-to-world pose.
pub fn world_to_camera(c2w: &[[f32; 4]; 3]) -> ([[f64; 3]; 3], [f64; 3]) {
    let m = c2w.map(|r| r.map(f64::from));
    // OpenCV axes: x right, y down, z forward = the OpenGL columns x, −y, −z.
    let c2w_cv = [0, 1, 2].map(|i| [m[i][0], -m[i][1], -m[i][2]]);
    let r = [0, 1, 2].map(|i| [0, 1, 2].map(|j| c2w_cv[j][i]));
    let c = [m[0][3], m[1][3], m[2][3]];
    let t = [0, 1, 2].map(|i| -(r[i][0] * c[0] + r[i][1] * c[1] + r[i][2] * c[2]));
    (r, t)
}

/// The COLMAP camera of `c`: PINHOLE, or OPENCV when it has lens distortion.
pub fn colmap_camera(id: u32, c: &Camera) -> ColmapCamera {
    let (fx, fy, cx, cy) = (f64::from(c.fx), f64::from(c.fy), f64::from(c.cx), f64::from(c.cy));
    let (model, params) = match c.distortion {
        None => ("PINHOLE", vec![fx, fy, cx, cy]),
        Some(d) => ("OPENCV", vec![fx, fy, cx, cy, d.k1.into(), d.k2.into(), d.p1.into(), d.p2.into()]),
    };
    let model = CameraModel::from_name(model).unwrap_or_else(|| panic!("{model} is a COLMAP model"));
    ColmapCamera { id, model, width: c.width as u64, height: c.height as u64, params }
}

/// Projects `x` (world) into an image with OpenCV's model: `None` when behind the camera or
/// outside the image.
pub fn project(camera: &ColmapCamera, r: &[[f64; 3]; 3], t: &[f64; 3], x: [f64; 3]) -> Option<[f64; 2]> {
    let p = [0, 1, 2].map(|i| r[i][0] * x[0] + r[i][1] * x[1] + r[i][2] * x[2] + t[i]);
    if p[2] <= 1e-9 {
        return None;
    }
    let (u, v) = (p[0] / p[2], p[1] / p[2]);
    let k = &camera.params;
    let (fx, fy, cx, cy, d) = match camera.model.name {
        "PINHOLE" => (k[0], k[1], k[2], k[3], [0.0; 4]),
        "SIMPLE_PINHOLE" => (k[0], k[0], k[1], k[2], [0.0; 4]),
        "SIMPLE_RADIAL" => (k[0], k[0], k[1], k[2], [k[3], 0.0, 0.0, 0.0]),
        "RADIAL" => (k[0], k[0], k[1], k[2], [k[3], k[4], 0.0, 0.0]),
        "OPENCV" => (k[0], k[1], k[2], k[3], [k[4], k[5], k[6], k[7]]),
        other => panic!("the writer projects only the supported models, not {other}"),
    };
    let r2 = u * u + v * v;
    let radial = 1.0 + d[0] * r2 + d[1] * r2 * r2;
    let ud = u * radial + 2.0 * d[2] * u * v + d[3] * (r2 + 2.0 * u * u);
    let vd = v * radial + d[2] * (r2 + 2.0 * v * v) + 2.0 * d[3] * u * v;
    let (px, py) = (fx * ud + cx, fy * vd + cy);
    let inside = px >= 0.0 && py >= 0.0 && px < camera.width as f64 && py < camera.height as f64;
    inside.then_some([px, py])
}

/// The model of `frames` (`(image name, camera)`), cameras shared where intrinsics are equal,
/// with `points` projected into the images that see them ([`add_points`]).
pub fn colmap_model(frames: &[(String, Camera)], points: &[[f64; 3]]) -> ColmapModel {
    let mut model = ColmapModel::default();
    let mut ids: Vec<(Camera, u32)> = Vec::new();
    for (k, (name, c)) in frames.iter().enumerate() {
        let mut key = c.clone();
        key.c2w = [[0.0; 4]; 3];
        let camera_id = match ids.iter().find(|(c, _)| *c == key) {
            Some((_, id)) => *id,
            None => {
                let id = ids.len() as u32 + 1;
                ids.push((key, id));
                model.cameras.insert(id, colmap_camera(id, c));
                id
            }
        };
        let (r, t) = world_to_camera(&c.c2w);
        model.images.push(ColmapImage {
            id: 10 + k as u32,
            qvec: matrix_to_quaternion(r),
            tvec: t,
            camera_id,
            name: name.clone(),
            points2d: Vec::new(),
        });
    }
    let poses: Vec<[[f32; 4]; 3]> = frames.iter().map(|(_, c)| c.c2w).collect();
    add_points(&mut model, &poses, points);
    model
}

/// Projects `points` into the images of `model` (whose poses are `poses`, in image order) with
/// the model's cameras, recording keypoints and tracks; points seen by fewer than two images
/// are dropped, as triangulation would.
pub fn add_points(model: &mut ColmapModel, poses: &[[[f32; 4]; 3]], points: &[[f64; 3]]) {
    let mut point_id = model.points.iter().map(|p| p.id).max().unwrap_or(0) + 1;
    for x in points {
        let mut seen = BTreeMap::new();
        for (k, im) in model.images.iter().enumerate() {
            let (r, t) = world_to_camera(&poses[k]);
            if let Some(uv) = project(&model.cameras[&im.camera_id], &r, &t, *x) {
                seen.insert(k, uv);
            }
        }
        if seen.len() < 2 {
            continue;
        }
        let mut track = Vec::new();
        for (k, uv) in seen {
            let im = &mut model.images[k];
            track.push((im.id, im.points2d.len() as u32));
            im.points2d.push((uv, point_id as i64));
        }
        model.points.push(ColmapPoint { id: point_id, xyz: *x, rgb: [200, 120, 40], error: 0.5, track });
        point_id += 1;
    }
}

/// The COLMAP image name of a Blender frame (`./train/r_0` → `train/r_0.png`).
pub fn colmap_name(blender: &str) -> String {
    format!("{}.png", blender.trim_start_matches("./"))
}

/// A Blender scene's frames as `(COLMAP image name, camera)`, train then val.
pub fn blender_frames(root: &Path) -> Result<Vec<(String, Camera)>, DataError> {
    let mut out = Vec::new();
    for split in [Split::Train, Split::Val] {
        for f in load_blender(root, split, &DataSection::default())?.frames {
            out.push((colmap_name(&f.name), f.camera));
        }
    }
    Ok(out)
}
