//! The NeRF model: a coarse pass of stratified samples and a fine pass of importance samples
//! drawn from the coarse weights, each rendered by the volume renderer (NeRF §5.2).

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::config::RunConfig;
use crate::models::nerf::field::{NerfField, NerfFieldConfig};
use crate::render::losses::mse;
use crate::render::ray_batch::RayBatch;
use crate::render::sampler::{Spacing, sample_pdf, stratified};
use crate::render::volume::{RenderOutput, render_rays};
use nerf_data::Rng;

/// Configuration of [`NerfModel`] (checkpoints store it as JSON).
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct NerfModelConfig {
    pub field: NerfFieldConfig,
    /// Stratified samples per ray (NeRF: 64).
    pub coarse_samples: usize,
    /// Importance samples per ray for the fine field (NeRF: 128); 0 = coarse only.
    pub fine_samples: usize,
    pub spacing: Spacing,
    /// Std of the noise added to raw density in training (NeRF: 1.0 on LLFF, 0 on Blender).
    pub raw_noise_std: f32,
}

impl Default for NerfModelConfig {
    fn default() -> Self {
        Self {
            field: NerfFieldConfig::new(),
            coarse_samples: 64,
            fine_samples: 128,
            spacing: Spacing::Depth,
            raw_noise_std: 0.0,
        }
    }
}

impl NerfModelConfig {
    /// The model `[model.nerf]` describes, seeded from `config.seed`.
    pub fn from_run(config: &RunConfig) -> Self {
        let n = &config.model.nerf;
        Self {
            field: NerfFieldConfig::new()
                .with_position_frequencies(n.position_frequencies)
                .with_direction_frequencies(n.direction_frequencies)
                .with_width(n.width)
                .with_depth(n.depth)
                .with_skips(n.skips.clone())
                .with_color_width(n.color_width)
                .with_density_activation(n.density_activation)
                .with_kernels(config.model.kernels)
                .with_seed(config.seed),
            coarse_samples: n.coarse_samples,
            fine_samples: n.fine_samples,
            spacing: n.spacing,
            raw_noise_std: n.raw_noise_std,
        }
    }
}

impl NerfModelConfig {
    /// Builds the model (the fine field gets its own weights, seeded apart from the coarse).
    pub fn init(&self, device: &Device) -> NerfModel {
        let fine = (self.fine_samples > 0)
            .then(|| self.field.clone().with_seed(self.field.seed.wrapping_add(0x5EED)).init(device));
        NerfModel {
            config: self.clone(),
            coarse: self.field.init(device),
            fine,
            coarse_samples: self.coarse_samples,
            fine_samples: self.fine_samples,
            spacing: self.spacing,
            raw_noise_std: self.raw_noise_std,
        }
    }
}

/// Typed output of [`NerfModel::forward`].
#[derive(Debug, Clone)]
pub struct NerfOutput {
    pub coarse: RenderOutput,
    pub fine: Option<RenderOutput>,
    /// `[rays, coarse_samples]` the coarse sample positions.
    pub coarse_t: Tensor<2>,
    /// `[rays, coarse + fine]` the fine pass's sorted positions.
    pub fine_t: Option<Tensor<2>>,
}

impl NerfOutput {
    /// The best available render: the fine pass if there is one.
    pub fn best(&self) -> &RenderOutput {
        self.fine.as_ref().unwrap_or(&self.coarse)
    }

    /// NeRF's loss: MSE of the coarse plus MSE of the fine render against `target` `[rays, 3]`.
    pub fn loss(&self, target: Tensor<2>) -> Tensor<1> {
        match &self.fine {
            Some(f) => mse(self.coarse.rgb.clone(), target.clone()) + mse(f.rgb.clone(), target),
            None => mse(self.coarse.rgb.clone(), target),
        }
    }
}

/// Coarse and fine NeRF fields with their samplers and the renderer.
#[derive(Module, Debug)]
pub struct NerfModel {
    pub coarse: NerfField,
    pub fine: Option<NerfField>,
    coarse_samples: usize,
    fine_samples: usize,
    #[module(skip)]
    spacing: Spacing,
    raw_noise_std: f32,
    /// The configuration it was built from; checkpoints store it.
    #[module(skip)]
    config: NerfModelConfig,
}

impl NerfModel {
    /// The configuration it was built from.
    pub fn config(&self) -> NerfModelConfig {
        self.config.clone()
    }

    /// Densities at `points` `[n · 3]` from the fine field (the coarse one without it), no
    /// gradients, in chunks of 16 384 points.
    pub fn density_at(&self, points: &[f32], device: &Device) -> Vec<f32> {
        let field = self.fine.as_ref().unwrap_or(&self.coarse).valid();
        let mut out = Vec::with_capacity(points.len() / 3);
        for chunk in points.chunks(3 << 14) {
            let x = Tensor::<2>::from_data(TensorData::new(chunk.to_vec(), [chunk.len() / 3, 3]), device);
            out.extend(field.density(x).into_data().convert::<f32>().iter::<f32>());
        }
        out
    }

    fn render_pass(
        &self,
        field: &NerfField,
        rays: &RayBatch,
        t: Tensor<2>,
        background: Tensor<2>,
        rng: Option<&mut Rng>,
    ) -> RenderOutput {
        let [n, s] = t.dims();
        let device = t.device();
        let norm = rays.directions.clone().powf_scalar(2.0).sum_dim(1).sqrt(); // [rays, 1]
        let unit = rays.directions.clone() / norm.clone(); // [rays, 3]
        let points = rays.origins.clone().unsqueeze_dim::<3>(1)
            + rays.directions.clone().unsqueeze_dim::<3>(1) * t.clone().unsqueeze_dim::<3>(2); // [rays, s, 3]
        let dirs = unit.unsqueeze_dim::<3>(1).expand([n, s, 3]);
        let noise = match rng {
            Some(rng) if self.raw_noise_std > 0.0 => {
                let v: Vec<f32> = (0..n * s).map(|_| (rng.normal() * f64::from(self.raw_noise_std)) as f32).collect();
                Some(Tensor::from_data(TensorData::new(v, [n * s, 1]), &device))
            }
            _ => None,
        };
        let out = field.forward(points.reshape([n * s, 3]), dirs.reshape([n * s, 3]), noise);
        render_rays(out.sigma.reshape([n, s]), out.rgb.reshape([n, s, 3]), t, norm, background)
    }

    /// Renders a batch: coarse pass, then (with a fine field) importance samples from the
    /// coarse weights, merged and sorted, through the fine field. `rng = Some` in training
    /// (jittered samples, density noise), `None` at evaluation (deterministic).
    pub fn forward(&self, rays: &RayBatch, mut rng: Option<&mut Rng>) -> NerfOutput {
        let background = rays.background.clone();
        let coarse_t =
            stratified(rays.near.clone(), rays.far.clone(), self.coarse_samples, self.spacing, rng.as_deref_mut());
        let coarse = self.render_pass(&self.coarse, rays, coarse_t.clone(), background.clone(), rng.as_deref_mut());
        let Some(fine_field) = &self.fine else {
            return NerfOutput { coarse, fine: None, coarse_t, fine_t: None };
        };
        let s = self.coarse_samples;
        // Bins between coarse midpoints, weighted by the interior coarse weights (NeRF).
        let mids = (coarse_t.clone().narrow(1, 1, s - 1) + coarse_t.clone().narrow(1, 0, s - 1)) * 0.5; // [n, s-1]
        let weights = coarse.weights.clone().expect("render_rays lays out its weights");
        let interior = weights.narrow(1, 1, s - 2); // [n, s-2]
        let extra = sample_pdf(mids, interior, self.fine_samples, rng.as_deref_mut());
        let fine_t = Tensor::cat(vec![coarse_t.clone().detach(), extra], 1).sort(1);
        let fine = self.render_pass(fine_field, rays, fine_t.clone(), background, rng);
        NerfOutput { coarse, fine: Some(fine), coarse_t, fine_t: Some(fine_t) }
    }
}
