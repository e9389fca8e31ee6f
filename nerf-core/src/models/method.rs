//! What a scene method is: two traits that every method folder (`nerf/`, `ngp/`, `mpi/`)
//! implements, so that the trainer, the evaluator, the renderer, the exporter and the run's
//! checkpoints know no method's internals.
//!
//! - [`MethodConfig`] is the method's *resolved shape* (`NerfModelConfig`, `NgpModelConfig`,
//!   `MpiModelConfig`): what a checkpoint stores to rebuild the module. It owns the method's
//!   side of the run config: checking its `[model.<kind>]` section, resolving `"auto"` sizes
//!   from the training cameras, building the module, the optimiser's settings and the memory
//!   estimate a run is refused by before anything is allocated.
//! - [`SceneMethod`] is the built module: forward pass and loss, the training hooks around
//!   each step, the state a checkpoint keeps beside the weights, and what the exporter and the
//!   renderer ask of a field.
//!
//! Every method is registered once, in [`crate::models::scene_model`]'s `scene_methods!` list,
//! which writes the `SceneModel` and `SceneModelConfig` enums and their one-line dispatch;
//! `docs/architecture.md` has the checklist for adding one.
//!
//! Checkpoints store [`SceneMethod::shape`] when they are written, not the shape the run
//! started with, so a method whose shape changes while it trains (a grid that grows, planes
//! that are added) resumes with the shape it had reached.

use burn::prelude::*;
use nerf_data::{Aabb, RayBatchCpu, Rng, SceneSplit};

use crate::config::{Checks, ConfigError, ModelKind, RunConfig};
use crate::kernels::Kernels;
use crate::models::forward_options::ForwardOptions;
use crate::models::model_state::{ModelState, StateError};
use crate::models::nerfw::latent_table::LatentTable;
use crate::models::scene_output::SceneOutput;
use crate::train::memory::MemoryEstimate;

/// The optimiser a method trains with: Adam with these moments' settings, whether each
/// parameter's step is the fused one-pass op (`kernels = "fused"`) or Burn's tensor ops, and
/// whether the fused step is lazy (`kernels/adam.rs`: values with a zero gradient are left).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamSettings {
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
    pub kernels: Kernels,
    pub lazy: bool,
}

impl Default for AdamSettings {
    /// Burn's defaults (`β₁ = 0.9, β₂ = 0.999, ε = 1e-5`) on tensor ops.
    fn default() -> Self {
        Self { beta_1: 0.9, beta_2: 0.999, epsilon: 1e-5, kernels: Kernels::Tensor, lazy: false }
    }
}

/// Parameters a method's optimiser steps at their own learning rate and schedule
/// (nerfstudio's parameter groups: a pose or appearance group beside the field, say). Every
/// parameter in no group follows the run's `train.lr` schedule.
#[derive(Debug, Clone)]
pub struct ParamGroup {
    /// What the group holds, for reports.
    pub name: String,
    pub params: Vec<burn::module::ParamId>,
    pub schedule: GroupSchedule,
}

/// A group's learning rate: `lr · final_ratio^(step / decay_steps)`, the run's exponential
/// decay with the group's own constants, times `min(1, step / warmup_steps)` (a linear
/// warm-up from 0; none when `warmup_steps` is 0).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupSchedule {
    pub lr: f64,
    pub final_ratio: f64,
    pub decay_steps: usize,
    pub warmup_steps: usize,
}

impl GroupSchedule {
    /// The rate at `step` (0-based).
    pub fn lr_at(&self, step: usize) -> f64 {
        let warmup = if self.warmup_steps == 0 { 1.0 } else { (step as f64 / self.warmup_steps as f64).min(1.0) };
        warmup * self.lr * self.final_ratio.powf(step as f64 / self.decay_steps.max(1) as f64)
    }
}

/// A scene method's resolved shape (see the module doc).
pub trait MethodConfig: Clone + std::fmt::Debug + serde::Serialize + serde::de::DeserializeOwned {
    /// The module it builds.
    type Method: SceneMethod<Config = Self>;

    /// The `model.kind` that selects it.
    const KIND: ModelKind;

    /// Checks the method's own config section (`[model.<kind>]` and what else only it reads);
    /// runs only when `model.kind` selects it, after the checks every run gets.
    fn validate(config: &RunConfig, checks: &Checks<'_>) -> Result<(), ConfigError>;

    /// Adds what a training run of the method needs in memory (its parameters with their
    /// gradients and moments, one step's activations) to `estimate`, from the config alone:
    /// it runs before anything is allocated, so it must not build the module (a size a
    /// thousand times too large is what it refuses).
    fn memory(config: &RunConfig, train: &SceneSplit, estimate: &mut MemoryEstimate);

    /// The optimiser's settings for this method.
    fn adam(config: &RunConfig) -> AdamSettings;

    /// The shape `config` describes for the scene `train` (`"auto"` sizes use its cameras).
    fn from_run(config: &RunConfig, train: &SceneSplit) -> Self;

    /// Builds the module.
    fn init(&self, device: &Device) -> Self::Method;

    /// Parameters the built module will have (its weights and biases, every table entry):
    /// computed from the shape, and pinned to `Module::num_params` of the built module by a
    /// test of each method.
    fn num_params(&self) -> usize;

    /// One line on the resolved shape for the start of a fit and `nerf-cli inspect`, where
    /// there is more to say than the config already says.
    fn describe(&self) -> Option<String> {
        None
    }

    /// Checks a shape read from a file (a checkpoint's) against the bounds its config section
    /// has, before anything is computed from it: a size that allocates without being a
    /// parameter (ngp's occupancy grid, its level list) is not caught by the parameter count.
    /// Shapes `from_run` resolves hold these bounds already.
    fn check_shape(&self) -> Result<(), String> {
        Ok(())
    }

    /// The shape a resume compares a checkpoint's `stored` shape with, when the config
    /// resolves to `self`: the two must be equal for the checkpoint to train on. By default
    /// it is `self`, so any difference is refused. A method whose shape changes while it trains
    /// (a grid that is subdivided at set steps) returns `self` with the parts that grow taken
    /// from `stored`, once it has checked that they may have grown from what `self` starts
    /// with; the model is then rebuilt from `stored` (checkpoints keep the grown shape,
    /// [`SceneMethod::shape`]).
    fn resume_shape(&self, _stored: &Self) -> Self {
        self.clone()
    }
}

/// A built scene method (see the module doc). Methods without occupancy structures, latents
/// or a density in space keep the defaults.
pub trait SceneMethod: Module + Sized {
    /// Its resolved shape.
    type Config: MethodConfig<Method = Self>;

    /// The shape it has now: what a checkpoint written now stores to rebuild it.
    fn shape(&self) -> Self::Config;

    /// Renders a CPU batch on `device` (the module's). `rng = Some` in training (jittered
    /// samples, density noise), `None` for a deterministic render.
    fn render_rays(
        &self,
        rays: &RayBatchCpu,
        device: &Device,
        options: &ForwardOptions,
        rng: Option<&mut Rng>,
    ) -> SceneOutput;

    /// The training loss of `out` against the target colours `[rays, 3]`.
    fn loss(&self, out: &SceneOutput, target: Tensor<2>) -> Tensor<1> {
        out.loss(target)
    }

    /// The parameter groups its optimiser steps at their own rates (none: every parameter
    /// follows `train.lr`). Asked once when a fit starts or resumes.
    fn param_groups(&self, _config: &RunConfig) -> Vec<ParamGroup> {
        Vec::new()
    }

    /// The hook before step `step` (0-based): the method's own upkeep, drawing from `rng`,
    /// and the options of the step's forward pass.
    fn before_step(&mut self, _step: usize, _config: &RunConfig, _rng: &mut Rng) -> ForwardOptions {
        ForwardOptions::default()
    }

    /// The hook after the step's forward pass.
    fn after_forward(&mut self, _options: &ForwardOptions, _out: &SceneOutput) {}

    /// The state a checkpoint keeps beside the weights.
    fn state(&self) -> ModelState {
        ModelState::default()
    }

    /// Restores what [`state`](Self::state) saved.
    fn restore_state(&mut self, _state: &ModelState) -> Result<(), StateError> {
        Ok(())
    }

    /// Before the first step of a fit (a fresh one or a resumed one): what the model learns
    /// from the training split beyond its rays (ngp marks the occupancy cells no training
    /// camera sees). Deterministic in `train`, so a resume repeats it to the same effect.
    fn prepare(&mut self, _config: &RunConfig, _train: &SceneSplit) {}

    /// Samples a render call may evaluate ([`ForwardOptions::sample_budget`]; 0 = no cap):
    /// methods that sample a fixed number per ray are bounded by the ray chunk already.
    fn render_sample_budget(&self) -> usize {
        0
    }

    /// Densities σ at `points` `[n · 3]` in the method's coordinates, without gradients, in
    /// chunks: the field that renders. `None` for a method with no density in space.
    fn density_at(&self, _points: &[f32], _device: &Device) -> Option<Vec<f32>> {
        None
    }

    /// The densities an export meshes: [`density_at`](Self::density_at), less what the
    /// method's renderer never samples (ngp: cells its occupancy grid marks empty).
    fn export_density(&self, points: &[f32], device: &Device) -> Option<Vec<f32>> {
        self.density_at(points, device)
    }

    /// The box its field is defined on, where that is not the scene box (ngp's grid box).
    fn field_box(&self) -> Option<Aabb> {
        None
    }

    /// The per-image appearance latents (NeRF-A/W), if it has them.
    fn appearance(&self) -> Option<&LatentTable> {
        None
    }

    /// Training images it keeps per-image latents for, if any.
    fn latent_images(&self) -> Option<usize> {
        None
    }
}
