//! The fitted multiplane image as a [`SceneMethod`]: `model.kind = "mpi"`, the `[model.mpi]`
//! section. It has no density in space, so it cannot be exported as a mesh.

use burn::prelude::*;
use nerf_data::{RayBatchCpu, Rng, SceneSplit};

use crate::config::{Auto, Checks, ConfigError, ModelKind, RunConfig};
use crate::models::forward_options::ForwardOptions;
use crate::models::method::{AdamSettings, MethodConfig, SceneMethod};
use crate::models::mpi::model::{MpiModel, MpiModelConfig};
use crate::models::scene_output::SceneOutput;
use crate::train::memory::{MemoryEstimate, PER_ACTIVATION, PER_PARAMETER};

impl MethodConfig for MpiModelConfig {
    type Method = MpiModel;
    const KIND: ModelKind = ModelKind::Mpi;

    fn validate(c: &RunConfig, checks: &Checks<'_>) -> Result<(), ConfigError> {
        let m = &c.model.mpi;
        checks.at_least("model.mpi.planes", m.planes, 2)?;
        for (key, v) in [("model.mpi.width", m.width), ("model.mpi.height", m.height)] {
            if let Auto::Value(v) = v {
                checks.at_least(key, v, 2)?;
            }
        }
        if !(m.padding.is_finite() && (0.0..=2.0).contains(&m.padding)) {
            return Err(checks.bad("model.mpi.padding", format!("{} must lie in [0, 2]", m.padding)));
        }
        if let Auto::Value(near) = m.near {
            checks.positive("model.mpi.near", f64::from(near))?;
        }
        if let Auto::Value(far) = m.far {
            if !(far > 0.0) {
                return Err(checks.bad("model.mpi.far", format!("{far} must be > 0")));
            }
            if let Auto::Value(near) = m.near
                && !(far > near)
            {
                return Err(checks.bad("model.mpi.far", format!("{far} must be beyond model.mpi.near ({near})")));
            }
        }
        checks.at_least("model.mpi.net_width", m.net_width, 1)?;
        checks.at_least("model.mpi.net_neighbours", m.net_neighbours, 2)?;
        if !(m.tv_weight.is_finite() && m.tv_weight >= 0.0) {
            return Err(checks.bad("model.mpi.tv_weight", format!("{} must be finite and ≥ 0", m.tv_weight)));
        }
        Ok(())
    }

    fn memory(config: &RunConfig, train: &SceneSplit, m: &mut MemoryEstimate) {
        // The plane sizes from a two-plane copy: the model's own geometry holds one depth per
        // plane, which an absurd `model.mpi.planes` must not allocate just to be refused.
        let mut two = config.clone();
        two.model.mpi.planes = 2;
        let c = MpiModelConfig::from_run(&two, train);
        let planes = config.model.mpi.planes as f64;
        let texels = planes * c.geometry.width as f64 * c.geometry.height as f64;
        m.add("the planes", "model.mpi.planes, model.mpi.width, model.mpi.height", texels * 4.0 * PER_PARAMETER);
        let reads = config.train.batch_size as f64 * planes * 4.0 * 4.0;
        m.add("one step's plane reads", "train.batch_size, model.mpi.planes", reads * 3.0 * PER_ACTIVATION);
    }

    fn adam(_config: &RunConfig) -> AdamSettings {
        AdamSettings::default()
    }

    fn from_run(config: &RunConfig, train: &SceneSplit) -> Self {
        MpiModelConfig::from_run(config, train)
    }

    fn init(&self, device: &Device) -> MpiModel {
        MpiModelConfig::init(self, device)
    }

    /// RGBA logits per texel of every plane.
    fn num_params(&self) -> usize {
        self.geometry.texels() * 4
    }

    fn describe(&self) -> Option<String> {
        let g = &self.geometry;
        Some(format!(
            "mpi: {} planes of {}×{} texels at depths {:.3}..{:.3}{}",
            g.planes(),
            g.width,
            g.height,
            g.depths.first().copied().unwrap_or(0.0),
            g.depths.last().copied().unwrap_or(0.0),
            if g.ndc.is_some() { " (rays in NDC)" } else { "" }
        ))
    }
}

impl SceneMethod for MpiModel {
    type Config = MpiModelConfig;

    fn shape(&self) -> MpiModelConfig {
        self.config.clone()
    }

    fn render_rays(
        &self,
        rays: &RayBatchCpu,
        _device: &Device,
        _options: &ForwardOptions,
        _rng: Option<&mut Rng>,
    ) -> SceneOutput {
        let out = self.forward(rays);
        let n = rays.len();
        SceneOutput {
            render: out.render,
            coarse: None,
            rays: n,
            samples: out.samples,
            marched: out.samples,
            transient: None,
            regulariser: Some(out.regulariser),
        }
    }
}
