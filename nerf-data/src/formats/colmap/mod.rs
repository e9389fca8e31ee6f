//! COLMAP sparse models (`data.kind = "colmap"`): `cameras`, `images` and `points3D` in the
//! binary or the text format, and the images they name.
//!
//! - **Where**: the model folder is `[data.colmap] sparse` under `data.path`, or the first of
//!   `sparse/0`, `sparse` and `data.path` itself that holds `cameras.bin` or `cameras.txt`; the
//!   binary files are read when both formats are present. Images are read from
//!   `[data.colmap] images` (default `images`) under `data.path`.
//! - **Cameras**: SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL and OPENCV; distortion is
//!   undistorted per pixel (the [`Camera`] model's `k1 k2 p1 p2`). Other models are refused by
//!   name. Intrinsics describe the model's image size and are scaled to the loaded image, which
//!   may be smaller (`images_4`, `data.downscale`) but must keep the aspect ratio (within a
//!   pixel).
//! - **Poses**: COLMAP stores world-to-camera `x_cam = R(q)·X + t` in OpenCV axes (x right,
//!   y down, z forward); the camera-to-world pose is `[Rᵀ | −Rᵀt]` with the y and z axes negated
//!   into this project's OpenGL axes. Pinned by a test that reprojects points into their
//!   recorded keypoints.
//! - **Normalisation** (`[data.colmap] normalize`, default on; see `normalize`): the world is
//!   moved so that the point the cameras frame is the origin, their mean up direction is +z and
//!   the framed region is `[−1, 1]³`, which is the scene box. `SceneSplit::to_source` records
//!   the inverse, so exports land in COLMAP's frame. Off, the model's coordinates are kept and
//!   the box is the framed region there.
//! - **Depth range**: `near`/`far` bound the box as the cameras see it; with sparse points, they
//!   are narrowed to the 0.1th and 99.9th percentiles of each image's point depths (LLFF's
//!   `imgs2poses` rule), ×0.9 and ×1.1.
//! - **Split rule**: images sorted by name; image `i` is held out (val and test) when
//!   `i % data.holdout_every == 0` (LLFF's every-8th protocol by default).

pub mod binary;
pub mod model;
pub mod normalize;
pub mod options;
pub mod text;

use std::collections::{BTreeMap, HashMap, HashSet};
use std::path::{Path, PathBuf};

use self::model::{ColmapCamera, ColmapImage, ColmapModel, quaternion_to_matrix};
use self::normalize::{CameraAxes, FAR_CAMERA, Framing, FramingNote, frame_capture, rotation_to_z};
use super::blender::check_missing;
use crate::camera::{Camera, Distortion};
use crate::data_section::DataSection;
use crate::error::DataError;
use crate::scene::{Aabb, Frame, SceneSplit, SourceTransform, Split};
use crate::vector::{dot, length, sub};

/// The folder holding a COLMAP model, and whether its files are binary.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ModelFiles {
    pub dir: PathBuf,
    pub binary: bool,
}

impl ModelFiles {
    /// The path of `stem` (`cameras`, `images`, `points3D`) in this model's format.
    pub fn file(&self, stem: &str) -> PathBuf {
        self.dir.join(format!("{stem}.{}", if self.binary { "bin" } else { "txt" }))
    }

    /// The model folder holding `cameras.bin` (preferred) or `cameras.txt`, if `dir` is one.
    pub fn at(dir: &Path) -> Option<Self> {
        [true, false]
            .into_iter()
            .map(|binary| Self { dir: dir.to_path_buf(), binary })
            .find(|m| m.file("cameras").is_file())
    }
}

/// The model folder of the capture at `root`: `sparse` under it when given, else the first of
/// `sparse/0`, `sparse` and `root` that holds a model.
pub fn find_model(root: &Path, sparse: &str) -> Result<ModelFiles, DataError> {
    let candidates: Vec<PathBuf> = if sparse.is_empty() {
        vec![root.join("sparse").join("0"), root.join("sparse"), root.to_path_buf()]
    } else {
        vec![root.join(sparse)]
    };
    candidates.iter().find_map(|d| ModelFiles::at(d)).ok_or_else(|| DataError::BadKey {
        path: root.to_path_buf(),
        message: format!(
            "no COLMAP model (cameras.bin or cameras.txt) in {}",
            candidates.iter().map(|d| d.display().to_string()).collect::<Vec<_>>().join(", ")
        ),
    })
}

fn read(path: &Path) -> Result<Option<Vec<u8>>, DataError> {
    match std::fs::read(path) {
        Ok(b) => Ok(Some(b)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(source) => Err(DataError::Io { path: path.to_path_buf(), source }),
    }
}

fn read_text(path: &Path, bytes: &[u8]) -> Result<String, DataError> {
    String::from_utf8(bytes.to_vec()).map_err(|e| DataError::Colmap {
        path: path.to_path_buf(),
        at: format!("byte {}", e.utf8_error().valid_up_to()),
        message: "not UTF-8 text".into(),
    })
}

/// Reads the model in `files` (`points3D` may be absent: no points).
pub fn read_model(files: &ModelFiles) -> Result<ColmapModel, DataError> {
    let need = |stem: &str| {
        let path = files.file(stem);
        read(&path)?.map(|b| (path.clone(), b)).ok_or(DataError::NotFound { path })
    };
    let (cam_path, cam_bytes) = need("cameras")?;
    let (img_path, img_bytes) = need("images")?;
    let pts_path = files.file("points3D");
    let pts_bytes = read(&pts_path)?;
    let (cameras, images, points) = if files.binary {
        (
            binary::parse_cameras(&cam_bytes, &cam_path)?,
            binary::parse_images(&img_bytes, &img_path)?,
            pts_bytes.map(|b| binary::parse_points(&b, &pts_path)).transpose()?.unwrap_or_default(),
        )
    } else {
        (
            text::parse_cameras(&read_text(&cam_path, &cam_bytes)?, &cam_path)?,
            text::parse_images(&read_text(&img_path, &img_bytes)?, &img_path)?,
            pts_bytes
                .map(|b| read_text(&pts_path, &b).and_then(|t| text::parse_points(&t, &pts_path)))
                .transpose()?
                .unwrap_or_default(),
        )
    };
    let (mut ids, mut names) = (HashSet::new(), HashSet::new());
    for im in &images {
        if !ids.insert(im.id) {
            let message = format!("image {} is listed twice", im.id);
            return Err(DataError::BadKey { path: img_path, message });
        }
        if !names.insert(im.name.as_str()) {
            let message = format!("image {} `{}`: another image has the same name", im.id, im.name);
            return Err(DataError::BadKey { path: img_path, message });
        }
    }
    let mut by_id = BTreeMap::new();
    for c in cameras {
        if let Some(old) = by_id.insert(c.id, c) {
            return Err(DataError::BadKey { path: cam_path, message: format!("camera {} is listed twice", old.id) });
        }
    }
    Ok(ColmapModel { cameras: by_id, images, points })
}

/// Writes `model` to `dir` in the binary (`true`) or text format.
pub fn write_model(model: &ColmapModel, dir: &Path, binary: bool) -> Result<(), DataError> {
    std::fs::create_dir_all(dir).map_err(|source| DataError::Write { path: dir.to_path_buf(), source })?;
    if binary { binary::write_binary(model, dir) } else { text::write_text(model, dir) }
}

/// A supported camera's pinhole intrinsics and distortion, in the model's pixels.
#[derive(Debug, Clone, Copy)]
struct Pinhole {
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    distortion: Option<Distortion>,
}

/// The largest camera side a model may give (pixels): past it a size is a damaged file (a
/// `u64` of 2⁶⁴ − 1), not a sensor.
pub const MAX_CAMERA_SIDE: u64 = 1 << 20;
/// The largest radial (`k1`, `k2`) and tangential (`p1`, `p2`) distortion coefficients read:
/// real lenses of the supported models stay far inside (|k1| below 1 for all but fisheyes).
pub const MAX_RADIAL: f32 = 10.0;
pub const MAX_TANGENTIAL: f32 = 1.0;

/// The intrinsics of a supported camera model (`None` for the others).
fn intrinsics(c: &ColmapCamera) -> Option<Pinhole> {
    let p = &c.params;
    let radial = |k1: f64, k2: f64, p1: f64, p2: f64| {
        [k1, k2, p1, p2].iter().any(|v| *v != 0.0).then_some(Distortion {
            k1: k1 as f32,
            k2: k2 as f32,
            p1: p1 as f32,
            p2: p2 as f32,
        })
    };
    let (fx, fy, cx, cy, distortion) = match c.model.name {
        "SIMPLE_PINHOLE" => (p[0], p[0], p[1], p[2], None),
        "PINHOLE" => (p[0], p[1], p[2], p[3], None),
        "SIMPLE_RADIAL" => (p[0], p[0], p[1], p[2], radial(p[3], 0.0, 0.0, 0.0)),
        "RADIAL" => (p[0], p[0], p[1], p[2], radial(p[3], p[4], 0.0, 0.0)),
        "OPENCV" => (p[0], p[1], p[2], p[3], radial(p[4], p[5], p[6], p[7])),
        _ => return None,
    };
    Some(Pinhole { fx, fy, cx, cy, distortion })
}

/// The camera-to-world pose (rows of `[R | t]`, OpenCV axes) of a COLMAP image.
pub fn camera_to_world(im: &ColmapImage) -> [[f64; 4]; 3] {
    let r = quaternion_to_matrix(im.qvec);
    let t = im.tvec;
    // R_c2w = Rᵀ, centre = −Rᵀ t.
    [0, 1, 2].map(|i| [r[0][i], r[1][i], r[2][i], -(r[0][i] * t[0] + r[1][i] * t[1] + r[2][i] * t[2])])
}

/// Loads one split of a COLMAP capture (`path` is the capture folder).
pub fn load_colmap(path: &Path, split: Split, options: &DataSection) -> Result<SceneSplit, DataError> {
    let o = &options.colmap;
    let files = find_model(path, &o.sparse)?;
    let model = read_model(&files)?;
    let images_file = files.file("images");
    let cameras_file = files.file("cameras");
    if model.images.len() < 2 {
        return Err(DataError::BadKey {
            path: images_file,
            message: format!("the model has {} registered image(s); a scene needs at least 2", model.images.len()),
        });
    }
    let mut images: Vec<&ColmapImage> = model.images.iter().collect();
    images.sort_by(|a, b| a.name.cmp(&b.name));
    // Each image's camera and its intrinsics, checked once.
    let mut cameras: Vec<(&ColmapCamera, Pinhole)> = Vec::with_capacity(images.len());
    for im in &images {
        let Some(c) = model.cameras.get(&im.camera_id) else {
            return Err(DataError::BadKey {
                path: images_file.clone(),
                message: format!(
                    "image {} `{}` uses camera {}, which {} does not list",
                    im.id,
                    im.name,
                    im.camera_id,
                    cameras_file.display()
                ),
            });
        };
        if !c.model.is_supported() {
            return Err(DataError::BadKey {
                path: cameras_file.clone(),
                message: format!(
                    "camera {} (used by image {} `{}`) is {}: only SIMPLE_PINHOLE, PINHOLE, SIMPLE_RADIAL, RADIAL and \
                     OPENCV are supported (undistort the images with `colmap image_undistorter` for others)",
                    c.id, im.id, im.name, c.model.name
                ),
            });
        }
        if c.width > MAX_CAMERA_SIDE || c.height > MAX_CAMERA_SIDE {
            return Err(DataError::BadKey {
                path: cameras_file.clone(),
                message: format!(
                    "camera {} (used by image {} `{}`) is {}x{} px: no camera is larger than {MAX_CAMERA_SIDE} px \
                     a side",
                    c.id, im.id, im.name, c.width, c.height
                ),
            });
        }
        let pinhole = intrinsics(c);
        if let Some(d) = pinhole.as_ref().and_then(|k| k.distortion)
            && !(d.k1.abs() <= MAX_RADIAL
                && d.k2.abs() <= MAX_RADIAL
                && d.p1.abs() <= MAX_TANGENTIAL
                && d.p2.abs() <= MAX_TANGENTIAL)
        {
            return Err(DataError::BadKey {
                path: cameras_file.clone(),
                message: format!(
                    "camera {} (used by image {} `{}`): distortion k1 = {}, k2 = {}, p1 = {}, p2 = {} is not a lens's \
                     (|k1|, |k2| ≤ {MAX_RADIAL}, |p1|, |p2| ≤ {MAX_TANGENTIAL}; undistort fisheye captures with \
                     `colmap image_undistorter`)",
                    c.id, im.id, im.name, d.k1, d.k2, d.p1, d.p2
                ),
            });
        }
        match pinhole {
            Some(k) if c.width > 0 && c.height > 0 && k.fx > 0.0 && k.fy > 0.0 => cameras.push((c, k)),
            _ => {
                return Err(DataError::BadKey {
                    path: cameras_file.clone(),
                    message: format!(
                        "camera {} ({} {}x{}, parameters {:?}) needs a size and positive focal lengths",
                        c.id, c.model.name, c.width, c.height, c.params
                    ),
                });
            }
        }
    }
    let image_dir = path.join(&o.images);
    let listed: Vec<(String, PathBuf)> =
        images.iter().map(|im| (format!("{} (image id {})", im.name, im.id), image_dir.join(&im.name))).collect();
    let mut warnings = Vec::new();
    let present = check_missing(&images_file, &listed, options, &mut warnings)?;

    // Framing from every registered image (all splits see the same world).
    let cv_poses: Vec<[[f64; 4]; 3]> = images.iter().map(|im| camera_to_world(im)).collect();
    let positions: HashMap<u64, [f64; 3]> = model.points.iter().map(|p| (p.id, p.xyz)).collect();
    // Each image's sparse-point depths along its optical axis, sorted.
    let depths: Vec<Vec<f64>> = images
        .iter()
        .map(|im| {
            let r = quaternion_to_matrix(im.qvec);
            let mut z: Vec<f64> = im
                .points2d
                .iter()
                .filter_map(|(_, id)| u64::try_from(*id).ok().and_then(|id| positions.get(&id)))
                .map(|x| dot(r[2], *x) + im.tvec[2])
                .filter(|z| *z > 0.0)
                .collect();
            z.sort_by(f64::total_cmp);
            z
        })
        .collect();
    let axes: Vec<CameraAxes> = cameras
        .iter()
        .zip(&cv_poses)
        .map(|((c, k), m)| {
            let tan = (c.width as f64 / (2.0 * k.fx)).max(c.height as f64 / (2.0 * k.fy));
            CameraAxes {
                centre: [m[0][3], m[1][3], m[2][3]],
                forward: [m[0][2], m[1][2], m[2][2]],
                up: [-m[0][1], -m[1][1], -m[2][1]],
                tan_half_fov: tan,
            }
        })
        .collect();
    let all_depths: Vec<f64> = depths.iter().flatten().copied().collect();
    let (framing, notes) = frame_capture(&axes, &all_depths)
        .map_err(|message| DataError::BadKey { path: images_file.clone(), message })?;
    for note in notes {
        let dir = files.dir.display();
        warnings.push(match note {
            FramingNote::DepthGuessed { depth } => format!(
                "{dir}: the cameras look in parallel and there are no sparse points: the scene depth is a guess \
                 (5 median camera spreads, {depth:.3} model units)"
            ),
            FramingNote::Outward => format!(
                "{dir}: the cameras look outward: the box is centred on their middle (median per axis), its half-size \
                 the \
                 median sparse-point depth (use model.ngp.contraction = \"mipnerf360\" for what lies beyond)"
            ),
            FramingNote::FarCameras(far) => {
                let names: Vec<&str> = far.iter().take(5).map(|&i| images[i].name.as_str()).collect();
                format!(
                    "{dir}: {} camera(s) lie more than {FAR_CAMERA}× the median camera distance from the centre \
                     ({}{}): the box's size is a median over the cameras, so they do not set it; check their poses",
                    far.len(),
                    names.join(", "),
                    if far.len() > 5 { ", …" } else { "" }
                )
            }
        });
    }
    let world = World::new(&framing, o.normalize);

    let every = options.holdout_every.max(1);
    let mut frames = Vec::new();
    let (mut near, mut far) = (f64::INFINITY, 0.0f64);
    let (mut pts_near, mut pts_far) = (f64::INFINITY, 0.0f64);
    for (i, im) in images.iter().enumerate() {
        if (i % every == 0) == (split == Split::Train) || !present[i] {
            continue;
        }
        let (c, k) = &cameras[i];
        let file = &listed[i].1;
        let image = super::read_frame_image(file, options.downscale)?;
        let (sx, sy) = (image.width as f64 / c.width as f64, image.height as f64 / c.height as f64);
        if (c.height as f64 * sx - image.height as f64).abs() > 1.0 {
            return Err(DataError::BadKey {
                path: file.clone(),
                message: format!(
                    "image {} `{}` is {}x{}, but camera {} is {}x{}: a different aspect ratio (images may be smaller \
                     than the camera, not cropped)",
                    im.id, im.name, image.width, image.height, c.id, c.width, c.height
                ),
            });
        }
        let c2w = world.pose(&cv_poses[i]);
        let camera = Camera::scaled([k.fx, k.fy, k.cx, k.cy], (sx, sy), (image.width, image.height), c2w, k.distortion);
        // Depths along the axis of the box's near and far faces, in world units.
        let centre = axes[i].centre;
        let d = length(sub(framing.centre, centre));
        let r = framing.radius * 3f64.sqrt();
        near = near.min((d - r).max(0.01 * d));
        far = far.max(d + r);
        let z = &depths[i];
        if !z.is_empty() {
            let pick = |q: f64| z[((z.len() - 1) as f64 * q).round() as usize];
            pts_near = pts_near.min(0.9 * pick(0.001));
            pts_far = pts_far.max(1.1 * pick(0.999));
        }
        frames.push(Frame { name: im.name.clone(), camera, image });
    }
    if pts_near < pts_far && pts_near.max(near) < pts_far.min(far) {
        (near, far) = (pts_near.max(near), pts_far.min(far));
    }
    let box_half = if o.normalize { 1.0 } else { framing.radius };
    let centre = world.point(framing.centre);
    let scene_box = Aabb {
        min: centre.map(|c| (f64::from(c) - box_half) as f32),
        max: centre.map(|c| (f64::from(c) + box_half) as f32),
    };
    let scene = SceneSplit {
        source: files.dir.clone(),
        split,
        frames,
        near: (near * world.scale) as f32,
        far: (far * world.scale) as f32,
        scene_box,
        background: options.background_color(),
        ndc: None,
        warnings,
        to_source: world.to_source(),
        points: model.points.iter().map(|p| world.point(p.xyz)).collect(),
    };
    scene.check()?;
    Ok(scene)
}

/// The similarity from the model's coordinates to the loaded world: `p ↦ s·R(p − c)`.
struct World {
    rotation: [[f64; 3]; 3],
    centre: [f64; 3],
    scale: f64,
}

impl World {
    fn new(f: &Framing, normalize: bool) -> Self {
        if normalize {
            Self { rotation: rotation_to_z(f.up), centre: f.centre, scale: 1.0 / f.radius }
        } else {
            Self { rotation: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], centre: [0.0; 3], scale: 1.0 }
        }
    }

    fn point(&self, p: [f64; 3]) -> [f32; 3] {
        let q = sub(p, self.centre);
        [0, 1, 2].map(|i| (self.scale * dot(self.rotation[i], q)) as f32)
    }

    /// An OpenCV camera-to-world pose as this project's OpenGL pose in the loaded world.
    fn pose(&self, m: &[[f64; 4]; 3]) -> [[f32; 4]; 3] {
        let col = |k: usize| [m[0][k], m[1][k], m[2][k]];
        let rot = |v: [f64; 3]| [0, 1, 2].map(|i| dot(self.rotation[i], v));
        let (x, y, z) = (rot(col(0)), rot(col(1)), rot(col(2)));
        let t = self.point(col(3));
        [0, 1, 2].map(|i| [x[i] as f32, -y[i] as f32, -z[i] as f32, t[i]])
    }

    /// The inverse, `p_source = (1/s)·(Rᵀp + s·c)`.
    fn to_source(&self) -> SourceTransform {
        let r = self.rotation;
        SourceTransform {
            rotation: [0, 1, 2].map(|i| [0, 1, 2].map(|j| r[j][i] as f32)),
            translation: self.centre.map(|c| (c * self.scale) as f32),
            scale: (1.0 / self.scale) as f32,
        }
    }
}
