//! What the viewer needs of a run beside its weights: the training cameras (drawn as frusta),
//! the sampling range and NDC space rays are made with, the background, a few validation
//! frames with their targets, and a first camera (the first training view).

use std::path::PathBuf;

use burn::prelude::Device;
use nerf_core::config::RunConfig;
use nerf_data::vector::{dot, normalize};
use nerf_data::{Aabb, Camera, ImageData, NdcSpace, SceneSplit};
use serde_json::{Value, json};

/// Validation frames the viewer keeps (their targets are shown beside renders).
pub const VAL_FRAMES: usize = 8;

/// A camera of the page: where it is, what it looks at, its vertical field of view.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PageCamera {
    pub eye: [f32; 3],
    pub target: [f32; 3],
    pub up: [f32; 3],
    pub fov_y: f32,
}

/// A validation frame: its camera and target image.
#[derive(Debug, Clone)]
pub struct ValFrame {
    pub name: String,
    pub camera: Camera,
    pub image: ImageData,
}

/// Everything the viewer renders with, except the weights.
#[derive(Debug, Clone)]
pub struct ViewScene {
    pub run_dir: PathBuf,
    pub model_kind: String,
    pub device: Device,
    /// Rays per forward pass (`eval.chunk`).
    pub chunk: usize,
    pub cameras: Vec<Camera>,
    pub near: f32,
    pub far: f32,
    pub ndc: Option<NdcSpace>,
    pub background: [f32; 3],
    pub scene_box: Aabb,
    pub val: Vec<ValFrame>,
    pub initial: PageCamera,
    /// Depth of the drawn frusta: a tenth of the first camera's distance to its target.
    pub frustum_depth: f32,
    /// The first training camera's distance to the scene box's centre (see [`Self::sampling_range`]).
    pub home_distance: f32,
}

impl ViewScene {
    /// The view of a run trained with `config` on `train` (and `val`, if any) in `run_dir`,
    /// rendered on `device`.
    pub fn new(
        run_dir: PathBuf,
        config: &RunConfig,
        train: &SceneSplit,
        val: Option<&SceneSplit>,
        device: Device,
    ) -> Self {
        let cameras: Vec<Camera> = train.frames.iter().map(|f| f.camera.clone()).collect();
        let initial = first_view(train);
        let distance = (0..3).map(|k| (initial.target[k] - initial.eye[k]).powi(2)).sum::<f32>().sqrt();
        let val = val
            .map(|v| {
                v.frames
                    .iter()
                    .take(VAL_FRAMES)
                    .map(|f| ValFrame {
                        name: f.name.clone(),
                        camera: f.camera.clone(),
                        image: f.image.composite(v.background),
                    })
                    .collect()
            })
            .unwrap_or_default();
        Self {
            run_dir,
            model_kind: serde_json::to_value(config.model.kind)
                .ok()
                .and_then(|v| v.as_str().map(str::to_owned))
                .unwrap_or_default(),
            device,
            chunk: config.eval.chunk.max(1),
            cameras,
            near: train.near,
            far: train.far,
            ndc: train.ndc,
            background: train.background,
            scene_box: train.scene_box,
            val,
            initial,
            frustum_depth: 0.1 * distance,
            home_distance: distance3(initial.eye, train.scene_box.centre()),
        }
    }

    /// The page's description of the scene (`GET /api/info`, without the live fields).
    pub fn info(&self) -> Value {
        let first = &self.cameras[0];
        let PageCamera { eye, target, up, fov_y } = self.initial;
        json!({
            "run": self.run_dir.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default(),
            "model": self.model_kind,
            "ndc": self.ndc.is_some(),
            "image": { "width": first.width, "height": first.height },
            "camera": { "eye": eye, "target": target, "up": up, "fov_y": fov_y },
            "scene_box": { "min": self.scene_box.min, "max": self.scene_box.max },
            "frustum_depth": self.frustum_depth,
            "val_frames": self.val.iter().map(|v| &v.name).collect::<Vec<_>>(),
            "limits": { "max_side": super::render_request::MAX_SIDE, "max_pixels": super::render_request::MAX_PIXELS },
        })
    }

    /// The `[near, far]` a ray from `eye` is sampled over: the training range in NDC scenes;
    /// in bounded scenes the training range moved by how much farther `eye` is from the scene
    /// box's centre than the first training camera, so that zooming out does not push the
    /// scene past `far` (nor zooming in put it before `near`). At a training camera's distance
    /// it is the training range exactly.
    pub fn sampling_range(&self, eye: [f32; 3]) -> (f32, f32) {
        if self.ndc.is_some() {
            return (self.near, self.far);
        }
        let b = &self.scene_box;
        let radius = distance3(b.min, b.max) / 2.0;
        shifted_range(self.near, self.far, self.home_distance, distance3(eye, b.centre()), radius)
    }

    /// The training cameras (`GET /api/cameras`): pose rows and intrinsics.
    pub fn cameras_json(&self) -> Value {
        Value::Array(
            self.cameras
                .iter()
                .map(|c| {
                    json!({ "c2w": c.c2w, "fx": c.fx, "fy": c.fy, "cx": c.cx, "cy": c.cy,
                            "width": c.width, "height": c.height })
                })
                .collect(),
        )
    }
}

fn distance3(a: [f32; 3], b: [f32; 3]) -> f32 {
    (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt()
}

/// `[near, far]` moved by `distance − home`; `near` kept above 0.1 % of the range, and `far`
/// reaching at least the far side of a sphere of `radius` about the centre.
fn shifted_range(near: f32, far: f32, home: f32, distance: f32, radius: f32) -> (f32, f32) {
    if distance == home {
        return (near, far);
    }
    let offset = distance - home;
    let lo = (near + offset).max(1e-3 * (far - near));
    let hi = (far + offset).max(distance + radius).max(lo + 1e-3 * (far - near));
    (lo, hi)
}

/// The first training camera's view: its eye and field of view, looking along its axis at the
/// depth of the scene box's centre (bounded scenes) or at the LLFF focus depth (NDC scenes),
/// "up" being the mean up vector of the training cameras.
fn first_view(train: &SceneSplit) -> PageCamera {
    let c = &train.frames[0].camera;
    let eye = c.centre();
    let forward = normalize([-c.c2w[0][2], -c.c2w[1][2], -c.c2w[2][2]]);
    let mut up = [0.0f32; 3];
    for f in &train.frames {
        for (k, u) in up.iter_mut().enumerate() {
            *u += f.camera.c2w[k][1];
        }
    }
    let up = if dot(up, up) > 1e-12 { normalize(up) } else { [c.c2w[0][1], c.c2w[1][1], c.c2w[2][1]] };
    let depth = match &train.ndc {
        Some(ndc) => ndc.focus_depth(),
        None => {
            let b = train.scene_box;
            let centre = b.centre();
            let along = dot([0, 1, 2].map(|k| centre[k] - eye[k]), forward);
            let size = (0..3).map(|k| (b.max[k] - b.min[k]).powi(2)).sum::<f32>().sqrt();
            along.max(0.1 * size.max(1e-3))
        }
    };
    let target = [0, 1, 2].map(|k| eye[k] + forward[k] * depth);
    let fov_y = 2.0 * (c.height as f32 / 2.0 / c.fy).atan().to_degrees();
    PageCamera { eye, target, up, fov_y }
}

#[cfg(test)]
mod tests {
    use super::shifted_range;

    #[test]
    fn the_sampling_range_follows_the_camera_away_from_the_scene_and_stays_positive() {
        // At the training distance: the training range, bit for bit.
        assert_eq!(shifted_range(2.0, 6.0, 4.0, 4.0, 2.6), (2.0, 6.0));
        // Twice as far: moved by 4, and far out to the far side of the scene's sphere.
        assert_eq!(shifted_range(2.0, 6.0, 4.0, 8.0, 2.6), (6.0, 10.6));
        assert_eq!(shifted_range(2.0, 6.0, 4.0, 8.0, 1.0), (6.0, 10.0));
        // Inside the box: near stays above 0 and far reaches the box's far side.
        let (lo, hi) = shifted_range(2.0, 6.0, 4.0, 0.5, 2.6);
        assert!((lo - 0.004).abs() < 1e-6 && (hi - 3.1).abs() < 1e-6, "{lo} {hi}");
    }
}
