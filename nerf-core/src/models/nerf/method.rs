//! Plain NeRF as a [`SceneMethod`]: `model.kind = "nerf"`, the `[model.nerf]` section.

use burn::prelude::*;
use nerf_data::{RayBatchCpu, Rng, SceneSplit};

use crate::config::{Checks, ConfigError, ModelKind, RunConfig};
use crate::encoding::frequency_width;
use crate::models::forward_options::ForwardOptions;
use crate::models::method::{AdamSettings, MethodConfig, SceneMethod};
use crate::models::nerf::model::{NerfModel, NerfModelConfig};
use crate::models::scene_output::SceneOutput;
use crate::render::ray_batch::RayBatch;
use crate::train::memory::{MemoryEstimate, PER_ACTIVATION, PER_PARAMETER, mlp_params};

impl NerfModelConfig {
    /// The widths of γ(x) and γ(d): NeRF's field keeps the raw input in both (the default of
    /// `FrequencyEncodingConfig`, which the field builds them with).
    fn encoded_widths(&self) -> (f64, f64) {
        let width = |octaves| frequency_width(3, octaves, true) as f64;
        (width(self.field.position_frequencies), width(self.field.direction_frequencies))
    }

    /// Parameters of one field (coarse or fine), in f64 so that no size overflows it.
    fn field_params(&self) -> f64 {
        let f = &self.field;
        let (pe, de) = self.encoded_widths();
        let (w, depth, cw) = (f.width as f64, f.depth as f64, f.color_width as f64);
        // Layer i + 1 (and the heads after the last layer) also read γ(x) after a skip at i.
        let last = f.depth.saturating_sub(1);
        let inner_skips = f.skips.iter().filter(|s| **s < last).count() as f64;
        let head_input = if f.skips.contains(&last) { w + pe } else { w };
        let trunk = (pe + 1.0) * w + (depth - 1.0).max(0.0) * (w + 1.0) * w + inner_skips * pe * w;
        let heads = (head_input + 1.0) * (1.0 + w) + mlp_params(w + de, cw, 1.0, 3.0);
        trunk + heads
    }

    /// Parameters of the model, in f64 (see [`MethodConfig::num_params`]).
    pub fn params(&self) -> f64 {
        let fields = if self.fine_samples > 0 { 2.0 } else { 1.0 };
        fields * self.field_params()
    }
}

impl MethodConfig for NerfModelConfig {
    type Method = NerfModel;
    const KIND: ModelKind = ModelKind::Nerf;

    fn validate(c: &RunConfig, checks: &Checks<'_>) -> Result<(), ConfigError> {
        let n = &c.model.nerf;
        checks.at_least("model.nerf.width", n.width, 1)?;
        checks.at_least("model.nerf.depth", n.depth, 1)?;
        checks.at_least("model.nerf.color_width", n.color_width, 1)?;
        checks.at_least("model.nerf.coarse_samples", n.coarse_samples, if n.fine_samples > 0 { 3 } else { 2 })?;
        if let Some(s) = n.skips.iter().find(|s| **s >= n.depth) {
            return Err(checks.bad("model.nerf.skips", format!("layer {s} does not exist (depth {})", n.depth)));
        }
        if !(n.raw_noise_std.is_finite() && n.raw_noise_std >= 0.0) {
            return Err(checks.bad("model.nerf.raw_noise_std", format!("{} must be finite and ≥ 0", n.raw_noise_std)));
        }
        Ok(())
    }

    fn memory(config: &RunConfig, _train: &SceneSplit, m: &mut MemoryEstimate) {
        let n = &config.model.nerf;
        let c = NerfModelConfig::from_run(config);
        let keys = "model.nerf.width, model.nerf.depth, model.nerf.color_width";
        m.add("the NeRF fields' parameters", keys, c.params() * PER_PARAMETER);
        let (pe, de) = c.encoded_widths();
        let (w, depth, cw) = (n.width as f64, n.depth as f64, n.color_width as f64);
        let (coarse, fine) = (n.coarse_samples as f64, n.fine_samples as f64);
        let samples = if n.fine_samples > 0 { 2.0 * coarse + fine } else { coarse };
        let per_sample = pe + de + 2.0 * w * (depth + 2.0) + 2.0 * cw + 16.0;
        m.add(
            "one step's activations",
            "train.batch_size, model.nerf.coarse_samples, model.nerf.fine_samples, model.nerf.width, \
             model.nerf.depth",
            config.train.batch_size as f64 * samples * per_sample * PER_ACTIVATION,
        );
    }

    fn adam(config: &RunConfig) -> AdamSettings {
        AdamSettings { kernels: config.model.kernels, ..AdamSettings::default() }
    }

    fn from_run(config: &RunConfig, _train: &SceneSplit) -> Self {
        NerfModelConfig::from_run(config)
    }

    fn init(&self, device: &Device) -> NerfModel {
        NerfModelConfig::init(self, device)
    }

    fn num_params(&self) -> usize {
        self.params() as usize
    }
}

impl SceneMethod for NerfModel {
    type Config = NerfModelConfig;

    fn shape(&self) -> NerfModelConfig {
        self.config()
    }

    fn render_rays(
        &self,
        rays: &RayBatchCpu,
        device: &Device,
        _options: &ForwardOptions,
        rng: Option<&mut Rng>,
    ) -> SceneOutput {
        let (batch, _) = RayBatch::from_cpu(rays, device);
        let out = self.forward(&batch, rng);
        let count = |t: &Tensor<2>| t.dims().iter().product::<usize>();
        let samples = count(&out.coarse_t) + out.fine_t.as_ref().map_or(0, count);
        let (render, coarse) = match out.fine {
            Some(fine) => (fine, Some(out.coarse)),
            None => (out.coarse, None),
        };
        let rays = rays.len();
        SceneOutput { render, coarse, rays, samples, marched: samples, transient: None, regulariser: None }
    }

    fn density_at(&self, points: &[f32], device: &Device) -> Option<Vec<f32>> {
        Some(NerfModel::density_at(self, points, device))
    }
}
