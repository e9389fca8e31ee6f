//! The registry of scene methods: `SceneModel` (the built module a scene fit trains) and
//! `SceneModelConfig` (its resolved shape, which checkpoints store), written by the
//! [`scene_methods!`] list from one line per method. Each method implements
//! [`MethodConfig`] and [`SceneMethod`] in its own folder (`nerf/`, `ngp/`, `mpi/`); what
//! here is said of a method is said by its implementation: the enums only delegate, one line
//! per method and call. `model.kind` selects the method; the trainer, the evaluator, the
//! renderer, the exporter and the checkpoints go through these two types only.

use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use nerf_data::{Aabb, RayBatchCpu, Rng, SceneSplit};
use serde::{Deserialize, Serialize};

use crate::config::{Checks, ConfigError, ModelKind, RunConfig};
use crate::models::forward_options::ForwardOptions;
use crate::models::method::{AdamSettings, MethodConfig, ParamGroup, SceneMethod};
use crate::models::model_state::{ModelState, StateError};
use crate::models::mpi::model::{MpiModel, MpiModelConfig};
use crate::models::nerf::model::{NerfModel, NerfModelConfig};
use crate::models::nerfw::latent_table::LatentTable;
use crate::models::ngp::model::{NgpModel, NgpModelConfig};
use crate::models::scene_output::SceneOutput;
use crate::train::memory::MemoryEstimate;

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

/// Writes the two enums and their dispatch from the list of methods:
/// `Variant(Module, Config)`, where `Config: MethodConfig<Method = Module>`. The variant's
/// name, lower-cased, is the `"kind"` tag checkpoints store. `fallback` is the method a
/// config whose `model.kind` names no scene method (`"mlp"`, the image fit, which has no
/// scene model and which validation keeps away from posed scenes) resolves to.
macro_rules! scene_methods {
    (fallback = $fallback:ident; $($variant:ident($module:ty, $config:ty)),+ $(,)?) => {
        /// A scene model: one of the registered methods.
        #[derive(Module, Debug)]
        // One model per run: boxing the larger variants would save nothing worth the indirection.
        #[allow(clippy::large_enum_variant)]
        pub enum SceneModel {
            $($variant($module),)+
        }

        /// The resolved shape of a scene model: what a checkpoint stores to rebuild it, tagged
        /// by kind (`{"kind": "ngp", ...}`), with every `"auto"` resolved.
        #[derive(Debug, Clone, Serialize, Deserialize)]
        #[serde(tag = "kind", rename_all = "lowercase")]
        pub enum SceneModelConfig {
            $($variant($config),)+
        }

        impl SceneModelConfig {
            /// The model `config` describes for the scene `train` (`"auto"` sizes use its cameras).
            pub fn from_run(config: &RunConfig, train: &SceneSplit) -> Self {
                $(if config.model.kind == <$config as MethodConfig>::KIND {
                    return Self::$variant(<$config as MethodConfig>::from_run(config, train));
                })+
                Self::$fallback(MethodConfig::from_run(config, train))
            }

            /// Checks the section of the method `config.model.kind` selects (none for `"mlp"`).
            pub(crate) fn validate_method(config: &RunConfig, checks: &Checks<'_>) -> Result<(), ConfigError> {
                $(if config.model.kind == <$config as MethodConfig>::KIND {
                    return <$config as MethodConfig>::validate(config, checks);
                })+
                Ok(())
            }

            /// Adds the memory a training run of `config`'s method needs to `estimate`.
            pub fn method_memory(config: &RunConfig, train: &SceneSplit, estimate: &mut MemoryEstimate) {
                $(if config.model.kind == <$config as MethodConfig>::KIND {
                    return <$config as MethodConfig>::memory(config, train, estimate);
                })+
            }

            /// The optimiser's settings for `config`'s method (Burn's Adam defaults for `"mlp"`).
            pub fn adam(config: &RunConfig) -> AdamSettings {
                $(if config.model.kind == <$config as MethodConfig>::KIND {
                    return <$config as MethodConfig>::adam(config);
                })+
                AdamSettings::default()
            }

            /// Builds the model.
            pub fn init(&self, device: &Device) -> SceneModel {
                match self { $(Self::$variant(c) => SceneModel::$variant(MethodConfig::init(c, device)),)+ }
            }

            /// The `model.kind` it builds.
            pub fn kind(&self) -> ModelKind {
                match self { $(Self::$variant(_) => <$config as MethodConfig>::KIND,)+ }
            }

            /// Parameters the built model has ([`MethodConfig::num_params`]).
            pub fn num_params(&self) -> usize {
                match self { $(Self::$variant(c) => MethodConfig::num_params(c),)+ }
            }

            /// One line on the resolved shape, for the start of a fit and `nerf-cli inspect`
            /// (`None` where the shape is the config's).
            pub fn describe(&self) -> Option<String> {
                match self { $(Self::$variant(c) => MethodConfig::describe(c),)+ }
            }

            /// Checks a shape read from a file ([`MethodConfig::check_shape`]).
            pub fn check_shape(&self) -> Result<(), String> {
                match self { $(Self::$variant(c) => MethodConfig::check_shape(c),)+ }
            }

            /// The shape a resume compares `stored` with ([`MethodConfig::resume_shape`]); a
            /// stored shape of another method is compared with `self` as it is.
            pub fn resume_shape(&self, stored: &Self) -> Self {
                match (self, stored) {
                    $((Self::$variant(c), Self::$variant(s)) => Self::$variant(MethodConfig::resume_shape(c, s)),)+
                    #[allow(unreachable_patterns)]
                    _ => self.clone(),
                }
            }
        }

        impl SceneModel {
            /// The resolved shape it has now ([`SceneMethod::shape`]).
            pub fn config(&self) -> SceneModelConfig {
                match self { $(Self::$variant(m) => SceneModelConfig::$variant(SceneMethod::shape(m)),)+ }
            }

            /// Renders a CPU batch on `device` (the model's). `options` say how (see
            /// [`ForwardOptions`]); `rng = Some` in training (jittered samples, density noise),
            /// `None` for a deterministic render.
            pub fn forward(
                &self,
                rays: &RayBatchCpu,
                device: &Device,
                options: &ForwardOptions,
                rng: Option<&mut Rng>,
            ) -> SceneOutput {
                match self { $(Self::$variant(m) => SceneMethod::render_rays(m, rays, device, options, rng),)+ }
            }

            /// The training loss of `out` against `target` `[rays, 3]` ([`SceneMethod::loss`]).
            pub fn loss(&self, out: &SceneOutput, target: Tensor<2>) -> Tensor<1> {
                match self { $(Self::$variant(m) => SceneMethod::loss(m, out, target),)+ }
            }

            /// The parameter groups its optimiser steps at their own rates ([`SceneMethod::param_groups`]).
            pub fn param_groups(&self, config: &RunConfig) -> Vec<ParamGroup> {
                match self { $(Self::$variant(m) => SceneMethod::param_groups(m, config),)+ }
            }

            /// The training hook before step `step` (0-based): the model's own upkeep (ngp
            /// updates its occupancy grid, drawing from `rng`) and the step's forward options.
            pub fn before_step(&mut self, step: usize, config: &RunConfig, rng: &mut Rng) -> ForwardOptions {
                match self { $(Self::$variant(m) => SceneMethod::before_step(m, step, config, rng),)+ }
            }

            /// The training hook after the step's forward pass.
            pub fn after_forward(&mut self, options: &ForwardOptions, out: &SceneOutput) {
                match self { $(Self::$variant(m) => SceneMethod::after_forward(m, options, out),)+ }
            }

            /// The state a checkpoint keeps beside the weights.
            pub fn state(&self) -> ModelState {
                match self { $(Self::$variant(m) => SceneMethod::state(m),)+ }
            }

            /// Restores what [`state`](Self::state) saved.
            pub fn restore_state(&mut self, state: &ModelState) -> Result<(), StateError> {
                match self { $(Self::$variant(m) => SceneMethod::restore_state(m, state),)+ }
            }

            /// Before a fit's first step ([`SceneMethod::prepare`]).
            pub fn prepare(&mut self, config: &RunConfig, train: &SceneSplit) {
                match self { $(Self::$variant(m) => SceneMethod::prepare(m, config, train),)+ }
            }

            /// Samples a render call may evaluate ([`ForwardOptions::sample_budget`]; 0 = no cap).
            pub fn render_sample_budget(&self) -> usize {
                match self { $(Self::$variant(m) => SceneMethod::render_sample_budget(m),)+ }
            }

            /// Densities σ at `points` `[n · 3]` in the model's coordinates (NDC for
            /// forward-facing scenes), without gradients, in chunks. `None` for a method with
            /// no density in space (an MPI).
            pub fn density_at(&self, points: &[f32], device: &Device) -> Option<Vec<f32>> {
                match self { $(Self::$variant(m) => SceneMethod::density_at(m, points, device),)+ }
            }

            /// The densities an export meshes ([`SceneMethod::export_density`]).
            pub fn export_density(&self, points: &[f32], device: &Device) -> Option<Vec<f32>> {
                match self { $(Self::$variant(m) => SceneMethod::export_density(m, points, device),)+ }
            }

            /// The box its field is defined on, where that is not the scene box.
            pub fn field_box(&self) -> Option<Aabb> {
                match self { $(Self::$variant(m) => SceneMethod::field_box(m),)+ }
            }

            /// The appearance latents, if the model has them (NeRF-A/W).
            pub fn appearance(&self) -> Option<&LatentTable> {
                match self { $(Self::$variant(m) => SceneMethod::appearance(m),)+ }
            }

            /// Training images the model keeps per-image latents for (NeRF-A/W), if any.
            pub fn latent_images(&self) -> Option<usize> {
                match self { $(Self::$variant(m) => SceneMethod::latent_images(m),)+ }
            }

            /// The weights as burnpack bytes: the variant's own record, so that a
            /// checkpoint's weights file holds the method's module record.
            pub fn record_bytes(&self) -> Result<Vec<u8>, RecordError> {
                let bytes = match self { $(Self::$variant(m) => m.clone().into_record().into_bytes(),)+ };
                Ok(bytes.map_err(|e| RecordError::Serialise(e.to_string()))?.to_vec())
            }

            /// This model with the weights of `bytes` (written by
            /// [`record_bytes`](Self::record_bytes)).
            pub fn with_record_bytes(self, bytes: Vec<u8>) -> Result<Self, RecordError> {
                let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes))
                    .map_err(|e| RecordError::Parse(e.to_string()))?;
                let misfit = |e: &dyn std::fmt::Display| RecordError::Misfit(e.to_string());
                Ok(match self {
                    $(Self::$variant(m) => Self::$variant(m.try_load_record(record).map_err(|e| misfit(&e))?),)+
                })
            }
        }
    };
}

// The registered methods: one line each.
scene_methods! {
    fallback = Nerf;
    Nerf(NerfModel, NerfModelConfig),
    Ngp(NgpModel, NgpModelConfig),
    Mpi(MpiModel, MpiModelConfig),
}

impl SceneModel {
    /// The MPI model, if this is one (for reading its geometry).
    pub fn mpi(&self) -> Option<&MpiModel> {
        match self {
            Self::Mpi(m) => Some(m),
            _ => None,
        }
    }

    /// The ngp model, if this is one (the run summary reports its grid's use).
    pub fn ngp(&self) -> Option<&NgpModel> {
        match self {
            Self::Ngp(m) => Some(m),
            _ => None,
        }
    }
}
