//! The MPI scene model (`model.kind = "mpi"`): the recipe of Stereo Magnification's renderer,
//! fitted directly ("render and compare") instead of predicted by a network:
//! rays → hits with every plane (the plane-induced homographies) → bilinear RGBA reads →
//! back-to-front over compositing. An optional total-variation term smooths the textures.
//!
//! Sizes follow the scene when the config says `"auto"` ([`MpiModelConfig::from_run`]): the
//! reference camera is the mean training pose (the identity for NDC scenes, whose frame the
//! LLFF loader centres there) with the first training camera's intrinsics; the texture is that
//! image grown by `padding` on each side; the planes span the scene's depth bounds.

use burn::prelude::*;
use nerf_data::{RayBatchCpu, SceneSplit, mean_pose};
use serde::{Deserialize, Serialize};

use crate::config::{MpiSection, RunConfig};
use crate::models::mpi::compositor::{Compositing, over_composite, volume_composite};
use crate::models::mpi::geometry::{MpiGeometry, MpiNdc, plane_depths};
use crate::models::mpi::planes::Mpi;
use crate::render::volume::RenderOutput;

/// Configuration of [`MpiModel`], every `"auto"` resolved (checkpoints store it as JSON).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpiModelConfig {
    pub geometry: MpiGeometry,
    pub compositing: Compositing,
    pub opaque_back: bool,
    /// Weight of the total-variation term in the loss.
    pub tv_weight: f32,
    /// Initial colour of every plane (the training images' mean).
    #[serde(alias = "init_colour")]
    pub init_color: [f32; 3],
}

impl MpiModelConfig {
    /// The MPI `[model.mpi]` describes for the scene `train`.
    pub fn from_run(config: &RunConfig, train: &SceneSplit) -> Self {
        let m = &config.model.mpi;
        let first = train.frames.first().map(|f| f.camera.clone());
        let (w, h, fx, fy, cx, cy) = match (&train.ndc, &first) {
            (Some(n), _) => (n.width as f32, n.height as f32, n.fx, n.fy, n.width as f32 / 2.0, n.height as f32 / 2.0),
            (None, Some(c)) => (c.width as f32, c.height as f32, c.fx, c.fy, c.cx, c.cy),
            (None, None) => (64.0, 64.0, 64.0, 64.0, 32.0, 32.0),
        };
        let p = m.padding.max(0.0);
        let width = m.width.or_else(|| (w * (1.0 + 2.0 * p)).round().max(2.0) as usize);
        let height = m.height.or_else(|| (h * (1.0 + 2.0 * p)).round().max(2.0) as usize);
        let (sx, sy) = (width as f32 / (w * (1.0 + 2.0 * p)), height as f32 / (h * (1.0 + 2.0 * p)));
        let (near, far) = depth_range(m, train);
        let pose = match train.ndc {
            Some(_) => nerf_data::IDENTITY_POSE,
            None => mean_pose(&train.frames.iter().map(|f| f.camera.c2w).collect::<Vec<_>>()),
        };
        let geometry = MpiGeometry {
            depths: plane_depths(near, far, m.planes),
            width,
            height,
            fx: fx * sx,
            fy: fy * sy,
            cx: (cx + p * w) * sx,
            cy: (cy + p * h) * sy,
            pose,
            ndc: train.ndc.as_ref().map(MpiNdc::from),
        };
        Self {
            geometry,
            compositing: m.compositing,
            opaque_back: m.opaque_back,
            tv_weight: m.tv_weight,
            init_color: mean_color(train),
        }
    }

    /// Builds the model (see [`Mpi::new`] for the initial planes).
    pub fn init(&self, device: &Device) -> MpiModel {
        MpiModel {
            mpi: Mpi::new(self.geometry.clone(), self.opaque_back, self.init_color, device),
            config: self.clone(),
        }
    }
}

/// The depths of the nearest and farthest plane: `model.mpi.near`/`far`, or the scene's depth
/// bounds (NDC scenes: 0.9 × the nearest bound, the farthest). A plane at infinity exists in
/// NDC only (`z' = 1`); world MPIs keep the scene's far.
pub(crate) fn depth_range(m: &MpiSection, split: &SceneSplit) -> (f32, f32) {
    let (near, far) = match &split.ndc {
        Some(n) => (0.9 * n.depth_bounds.0, n.depth_bounds.1),
        None => (split.near.max(1e-3), split.far),
    };
    let chosen = m.far.or_else(|| far);
    (m.near.or_else(|| near), if chosen.is_finite() || split.ndc.is_some() { chosen } else { far })
}

/// The mean colour of (up to 16 frames of) a split, on its background.
fn mean_color(train: &SceneSplit) -> [f32; 3] {
    let mut sum = [0f64; 3];
    let mut n = 0usize;
    let stride = train.frames.len().div_ceil(16).max(1);
    for f in train.frames.iter().step_by(stride) {
        for p in 0..f.image.len() {
            let c = f.image.rgb(p, train.background);
            for k in 0..3 {
                sum[k] += f64::from(c[k]);
            }
            n += 1;
        }
    }
    if n == 0 {
        return [0.5; 3];
    }
    sum.map(|s| (s / n as f64) as f32)
}

/// The MPI scene model.
#[derive(Module, Debug)]
pub struct MpiModel {
    pub mpi: Mpi,
    #[module(skip)]
    pub config: MpiModelConfig,
}

/// Typed output of [`MpiModel::forward`].
#[derive(Debug, Clone)]
pub struct MpiOutput {
    pub render: RenderOutput,
    /// `tv_weight ·` the stochastic total variation of the texels read.
    pub regulariser: Tensor<1>,
    /// Plane reads (rays × planes).
    pub samples: usize,
}

impl MpiModel {
    /// Renders a CPU ray batch on the model's device.
    pub fn forward(&self, rays: &RayBatchCpu) -> MpiOutput {
        let hits = self.config.geometry.samples(rays);
        let s = self.mpi.sample(&hits);
        let n = rays.len();
        let background = Tensor::<2>::from_data(TensorData::new(rays.background.clone(), [n, 3]), &self.mpi.device());
        let render = match self.config.compositing {
            Compositing::Over => over_composite(s.rgb, s.alpha, s.t, background),
            Compositing::Volume => volume_composite(s.rgb, s.alpha, s.t, s.ray_norm, background),
        };
        MpiOutput { render, regulariser: s.total_variation * self.config.tv_weight, samples: n * hits.planes }
    }
}
