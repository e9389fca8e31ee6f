//! The model a scene fit trains: plain NeRF (coarse + fine MLPs), instant-ngp (hash grid,
//! occupancy grid, ray marching) or a multiplane image, chosen by `model.kind`. One forward interface for the
//! trainer, the evaluator and the renderer.

use burn::prelude::*;
use nerf_data::{RayBatchCpu, SceneSplit};

use crate::config::{ModelKind, RunConfig};
use crate::renderer::RenderOutput;
use crate::{Appearance, MpiModel, MpiModelConfig, NerfModel, NerfModelConfig, NgpModel, NgpModelConfig, NgpSizing, RayBatch, Rng, TransientRender};

/// A scene model.
#[derive(Module, Debug)]
pub enum SceneModel {
    Nerf(NerfModel),
    Ngp(NgpModel),
    Mpi(MpiModel),
}

/// The resolved shape of a scene model: what a checkpoint needs to rebuild it.
#[derive(Debug, Clone)]
pub enum SceneModelConfig {
    Nerf(NerfModelConfig),
    /// The NGP model with its `"auto"` sizes resolved, and what the sizing saw.
    Ngp(NgpModelConfig, Option<NgpSizing>),
    Mpi(MpiModelConfig),
}

impl SceneModelConfig {
    /// The model `config` describes for the scene `train` (`"auto"` sizes use its cameras).
    pub fn from_run(config: &RunConfig, train: &SceneSplit) -> Self {
        match config.model.kind {
            ModelKind::Ngp => {
                let (c, sizing) = NgpModelConfig::from_run(config, train);
                Self::Ngp(c, Some(sizing))
            }
            ModelKind::Mpi => Self::Mpi(MpiModelConfig::from_run(config, train)),
            _ => Self::Nerf(NerfModelConfig::from_run(config)),
        }
    }

    /// Builds the model.
    pub fn init(&self, device: &Device) -> SceneModel {
        match self {
            Self::Nerf(c) => SceneModel::Nerf(c.init(device)),
            Self::Ngp(c, _) => SceneModel::Ngp(c.init(device)),
            Self::Mpi(c) => SceneModel::Mpi(c.init(device)),
        }
    }
}

/// Typed output of [`SceneModel::forward`].
#[derive(Debug, Clone)]
pub struct SceneOutput {
    /// The final render (NeRF: the fine pass if there is one).
    pub render: RenderOutput,
    /// NeRF's coarse pass when a fine pass exists (it is part of the loss).
    pub coarse: Option<RenderOutput>,
    /// Rays rendered: the first `rays` of the batch.
    pub rays: usize,
    /// Field evaluations with gradients.
    pub samples: usize,
    /// Samples before early ray termination (NGP; equal to `samples` for NeRF).
    pub marched: usize,
    /// NeRF-W's transient parts (training renders of a model with a transient head).
    pub transient: Option<TransientRender>,
    /// A weighted regulariser added to the loss (the MPI's total variation).
    pub regulariser: Option<Tensor<1>>,
}

impl SceneOutput {
    /// The loss against `target` `[rays, 3]`: the MSE of the render (plus the coarse
    /// pass's); with a transient field NeRF-W's eq. 13,
    /// `mean_r(‖C − Ĉ‖² / 2β̂² + ln β̂) + λ_u · mean(σ_τ)` (`ln β̂ = ½ ln β̂²`); plus the
    /// regulariser, if any.
    pub fn loss(&self, target: Tensor<2>) -> Tensor<1> {
        let data = self.data_loss(target);
        match &self.regulariser {
            Some(r) => data + r.clone(),
            None => data,
        }
    }

    fn data_loss(&self, target: Tensor<2>) -> Tensor<1> {
        let mse = |r: &RenderOutput| (r.rgb.clone() - target.clone()).powf_scalar(2.0).mean();
        if let Some(t) = &self.transient {
            let rays = self.rays;
            let squared = (self.render.rgb.clone() - target).powf_scalar(2.0).sum_dim(1).reshape([rays]); // [rays]
            let beta = t.beta.clone();
            let data = (squared / (beta.clone().powf_scalar(2.0) * 2.0)).mean() + beta.log().mean();
            return data + t.sigma.clone().mean() * t.density_weight;
        }
        match &self.coarse {
            Some(c) => mse(&self.render) + mse(c),
            None => mse(&self.render),
        }
    }
}

impl SceneModel {
    /// Renders a CPU batch on `device` (the model's). `sample_budget` (0 = every ray),
    /// `early_stop` (early ray termination) and `appearance` (NeRF-W latents) apply to NGP;
    /// `rng = Some` in training.
    pub fn forward(&self, rays: &RayBatchCpu, device: &Device, sample_budget: usize, early_stop: bool, rng: Option<&mut Rng>, appearance: &Appearance) -> SceneOutput {
        match self {
            Self::Nerf(m) => {
                let (batch, _) = RayBatch::from_cpu(rays, device);
                let out = m.forward(&batch, rng);
                let count = |t: &Tensor<2>| t.dims().iter().product::<usize>();
                let samples = count(&out.coarse_t) + out.fine_t.as_ref().map_or(0, count);
                match out.fine {
                    Some(fine) => SceneOutput { render: fine, coarse: Some(out.coarse), rays: rays.len(), samples, marched: samples, transient: None, regulariser: None },
                    None => SceneOutput { render: out.coarse, coarse: None, rays: rays.len(), samples, marched: samples, transient: None, regulariser: None },
                }
            }
            Self::Ngp(m) => {
                let out = m.forward(rays, sample_budget, early_stop, rng, appearance);
                SceneOutput { render: out.render, coarse: None, rays: out.rays, samples: out.samples, marched: out.marched, transient: out.transient, regulariser: None }
            }
            Self::Mpi(m) => {
                let out = m.forward(rays);
                let n = rays.len();
                SceneOutput { render: out.render, coarse: None, rays: n, samples: out.samples, marched: out.samples, transient: None, regulariser: Some(out.regulariser) }
            }
        }
    }

    /// The appearance latents, if the model has them (NeRF-A/W).
    pub fn appearance(&self) -> Option<&crate::LatentTable> {
        self.ngp().and_then(|m| m.field.appearance.as_ref())
    }

    /// The NGP model, if this is one.
    pub fn ngp(&self) -> Option<&NgpModel> {
        match self {
            Self::Ngp(m) => Some(m),
            Self::Nerf(_) | Self::Mpi(_) => None,
        }
    }

    /// The MPI model, if this is one.
    pub fn mpi(&self) -> Option<&MpiModel> {
        match self {
            Self::Mpi(m) => Some(m),
            _ => None,
        }
    }

    /// The NGP model, mutably (the trainer updates its occupancy grid).
    pub fn ngp_mut(&mut self) -> Option<&mut NgpModel> {
        match self {
            Self::Ngp(m) => Some(m),
            Self::Nerf(_) | Self::Mpi(_) => None,
        }
    }
}
