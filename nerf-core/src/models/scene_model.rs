//! The model a scene fit trains: plain NeRF (coarse + fine MLPs), instant-ngp (hash grid,
//! occupancy grid, ray marching) or a multiplane image, chosen by `model.kind`. One forward
//! interface for the trainer, the evaluator and the renderer; the model owns its training
//! hooks ([`SceneModel::before_step`], [`SceneModel::after_forward`]) and the state a
//! checkpoint keeps beside its weights ([`SceneModel::state`]).

use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use nerf_data::{RayBatchCpu, Rng, SceneSplit};
use serde::{Deserialize, Serialize};

use crate::config::{ModelKind, RunConfig};
use crate::models::forward_options::ForwardOptions;
use crate::models::model_state::{ModelState, StateError};
use crate::models::mpi::model::{MpiModel, MpiModelConfig};
use crate::models::nerf::model::{NerfModel, NerfModelConfig};
use crate::models::nerfw::latent_table::LatentTable;
use crate::models::ngp::model::{NgpModel, NgpModelConfig};
use crate::models::scene_output::SceneOutput;
use crate::render::ray_batch::RayBatch;

/// Weights that cannot be written or read back.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    #[error("cannot serialise the model: {0}")]
    Serialise(String),
    #[error("not a burnpack record: {0}")]
    Parse(String),
    #[error("the weights do not fit the model: {0}")]
    Misfit(String),
}

/// A scene model.
#[derive(Module, Debug)]
// One model per run: boxing the larger variants would save nothing worth the indirection.
#[allow(clippy::large_enum_variant)]
pub enum SceneModel {
    Nerf(NerfModel),
    Ngp(NgpModel),
    Mpi(MpiModel),
}

/// The resolved shape of a scene model: what a checkpoint stores to rebuild it, tagged by
/// kind (`{"kind": "ngp", ...}`), with every `"auto"` resolved.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum SceneModelConfig {
    Nerf(NerfModelConfig),
    Ngp(NgpModelConfig),
    Mpi(MpiModelConfig),
}

impl SceneModelConfig {
    /// The model `config` describes for the scene `train` (`"auto"` sizes use its cameras).
    pub fn from_run(config: &RunConfig, train: &SceneSplit) -> Self {
        match config.model.kind {
            ModelKind::Ngp => Self::Ngp(NgpModelConfig::from_run(config, train)),
            ModelKind::Mpi => Self::Mpi(MpiModelConfig::from_run(config, train)),
            ModelKind::Nerf | ModelKind::Mlp => Self::Nerf(NerfModelConfig::from_run(config)),
        }
    }

    /// Builds the model.
    pub fn init(&self, device: &Device) -> SceneModel {
        match self {
            Self::Nerf(c) => SceneModel::Nerf(c.init(device)),
            Self::Ngp(c) => SceneModel::Ngp(c.init(device)),
            Self::Mpi(c) => SceneModel::Mpi(c.init(device)),
        }
    }

    /// The `model.kind` it builds.
    pub fn kind(&self) -> ModelKind {
        match self {
            Self::Nerf(_) => ModelKind::Nerf,
            Self::Ngp(_) => ModelKind::Ngp,
            Self::Mpi(_) => ModelKind::Mpi,
        }
    }

    /// One line on the resolved shape, for the start of a fit and `nerf-cli inspect`
    /// (`None` for NeRF, whose shape is the config's).
    pub fn describe(&self) -> Option<String> {
        match self {
            Self::Nerf(_) => None,
            Self::Ngp(c) => c.sizing.map(|s| {
                format!(
                    "ngp: scene box spans {:.0} px; hash {} levels × {} features, 2^{} rows max ({} rows), \
                     resolution {}..{}; occupancy grid {}³; step {:.4}",
                    s.box_pixels,
                    s.levels,
                    c.field.hash.features,
                    s.log2_table,
                    c.field.hash.table_rows(),
                    c.field.hash.base_resolution,
                    s.finest_resolution,
                    s.grid_resolution,
                    s.step
                )
            }),
            Self::Mpi(c) => {
                let g = &c.geometry;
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
    }
}

impl SceneModel {
    /// Samples a render call may evaluate ([`ForwardOptions::sample_budget`]; 0 = no cap):
    /// instant-ngp's, which bounds its per-sample tensors whatever its occupancy grid holds;
    /// the other models sample a fixed number per ray, which the ray chunk already bounds.
    pub fn render_sample_budget(&self) -> usize {
        match self {
            Self::Ngp(m) => m.render_sample_budget(),
            _ => 0,
        }
    }

    /// Renders a CPU batch on `device` (the model's). `options` say how (see
    /// [`ForwardOptions`]); `rng = Some` in training (jittered samples, density noise), `None`
    /// for a deterministic render.
    pub fn forward(
        &self,
        rays: &RayBatchCpu,
        device: &Device,
        options: &ForwardOptions,
        rng: Option<&mut Rng>,
    ) -> SceneOutput {
        match self {
            Self::Nerf(m) => {
                let (batch, _) = RayBatch::from_cpu(rays, device);
                let out = m.forward(&batch, rng);
                let count = |t: &Tensor<2>| t.dims().iter().product::<usize>();
                let samples = count(&out.coarse_t) + out.fine_t.as_ref().map_or(0, count);
                let (render, coarse) = match out.fine {
                    Some(fine) => (fine, Some(out.coarse)),
                    None => (out.coarse, None),
                };
                let rays = rays.len();
                SceneOutput { render, coarse, rays, samples, marched: samples, transient: None, regulariser: None }
            }
            Self::Ngp(m) => {
                let out = m.forward(rays, options, rng);
                SceneOutput {
                    render: out.render,
                    coarse: None,
                    rays: out.rays,
                    samples: out.samples,
                    marched: out.marched,
                    transient: out.transient,
                    regulariser: None,
                }
            }
            Self::Mpi(m) => {
                let out = m.forward(rays);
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
    }

    /// Densities σ at `points` `[n · 3]` in the model's coordinates (NDC for forward-facing
    /// scenes), without gradients, in chunks: NeRF's fine field where it has one (the field
    /// that renders), ngp's static field. `None` for an MPI, which has no density in space.
    pub fn density_at(&self, points: &[f32], device: &Device) -> Option<Vec<f32>> {
        match self {
            Self::Nerf(m) => Some(m.density_at(points, device)),
            Self::Ngp(m) => Some(m.density_at(points)),
            Self::Mpi(_) => None,
        }
    }

    /// The training hook before step `step` (0-based): the model's own upkeep (NGP updates
    /// its occupancy grid, drawing from `rng`) and the options of the step's forward pass.
    pub fn before_step(&mut self, step: usize, config: &RunConfig, rng: &mut Rng) -> ForwardOptions {
        match self {
            Self::Ngp(m) => m.before_step(step, config, rng),
            Self::Nerf(_) | Self::Mpi(_) => ForwardOptions::default(),
        }
    }

    /// The training hook after the step's forward pass (NGP measures what early termination
    /// culled).
    pub fn after_forward(&mut self, options: &ForwardOptions, out: &SceneOutput) {
        if let Self::Ngp(m) = self {
            m.after_forward(options, out.samples, out.marched);
        }
    }

    /// The weights as burnpack bytes: the variant's own record, so that a checkpoint's weights
    /// file holds a `NerfModel`, `NgpModel` or `MpiModel` record.
    pub fn record_bytes(&self) -> Result<Vec<u8>, RecordError> {
        let bytes = match self {
            Self::Nerf(m) => m.clone().into_record().into_bytes(),
            Self::Ngp(m) => m.clone().into_record().into_bytes(),
            Self::Mpi(m) => m.clone().into_record().into_bytes(),
        };
        Ok(bytes.map_err(|e| RecordError::Serialise(e.to_string()))?.to_vec())
    }

    /// This model with the weights of `bytes` (written by [`record_bytes`](Self::record_bytes)).
    pub fn with_record_bytes(self, bytes: Vec<u8>) -> Result<Self, RecordError> {
        let record =
            ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes)).map_err(|e| RecordError::Parse(e.to_string()))?;
        let misfit = |e: &dyn std::fmt::Display| RecordError::Misfit(e.to_string());
        Ok(match self {
            Self::Nerf(m) => Self::Nerf(m.try_load_record(record).map_err(|e| misfit(&e))?),
            Self::Ngp(m) => Self::Ngp(m.try_load_record(record).map_err(|e| misfit(&e))?),
            Self::Mpi(m) => Self::Mpi(m.try_load_record(record).map_err(|e| misfit(&e))?),
        })
    }

    /// The state a checkpoint keeps beside the weights (empty for NeRF and MPI).
    pub fn state(&self) -> ModelState {
        match self {
            Self::Ngp(m) => m.state(),
            Self::Nerf(_) | Self::Mpi(_) => ModelState::default(),
        }
    }

    /// Restores what [`state`](Self::state) saved.
    pub fn restore_state(&mut self, state: &ModelState) -> Result<(), StateError> {
        match self {
            Self::Ngp(m) => m.restore_state(state),
            Self::Nerf(_) | Self::Mpi(_) => Ok(()),
        }
    }

    /// The resolved shape it was built from.
    pub fn config(&self) -> SceneModelConfig {
        match self {
            Self::Nerf(m) => SceneModelConfig::Nerf(m.config()),
            Self::Ngp(m) => SceneModelConfig::Ngp(m.config.clone()),
            Self::Mpi(m) => SceneModelConfig::Mpi(m.config.clone()),
        }
    }

    /// The appearance latents, if the model has them (NeRF-A/W).
    pub fn appearance(&self) -> Option<&LatentTable> {
        self.ngp().and_then(|m| m.field.appearance.as_ref())
    }

    /// Training images the model keeps per-image latents for (NeRF-A/W), if any.
    pub fn latent_images(&self) -> Option<usize> {
        self.ngp().map(|m| m.config.field.nerfw.images).filter(|n| *n > 0)
    }

    /// The MPI model, if this is one.
    pub fn mpi(&self) -> Option<&MpiModel> {
        match self {
            Self::Mpi(m) => Some(m),
            Self::Nerf(_) | Self::Ngp(_) => None,
        }
    }

    /// The NGP model, if this is one.
    pub fn ngp(&self) -> Option<&NgpModel> {
        match self {
            Self::Ngp(m) => Some(m),
            Self::Nerf(_) | Self::Mpi(_) => None,
        }
    }
}
