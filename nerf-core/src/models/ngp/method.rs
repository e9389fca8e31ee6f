//! instant-ngp (with NeRF-W's additions) as a [`SceneMethod`]: `model.kind = "ngp"`, the
//! `[model.ngp]` and `[model.nerfw]` sections. The occupancy grid's upkeep is its training
//! hook, and the grid is the state its checkpoints keep beside the weights.

use burn::prelude::*;
use nerf_data::{Aabb, RayBatchCpu, Rng, SceneSplit};

use crate::config::ngp::{Contraction, Marcher, NgpEncoding};
use crate::config::{Auto, Checks, ConfigError, DataKind, ModelKind, RunConfig};
use crate::encoding::SpatialEncodingConfig;
use crate::kernels::Kernels;
use crate::models::forward_options::ForwardOptions;
use crate::models::method::{AdamSettings, GroupSchedule, MethodConfig, ParamGroup, SceneMethod};
use crate::models::model_state::{ModelState, StateError};
use crate::models::nerfw::appearance::Appearance;
use crate::models::nerfw::latent_table::LatentTable;
use crate::models::ngp::model::{CULLED, NgpModel, NgpModelConfig, OCCUPANCY, OCCUPANCY_UPDATES};
use crate::models::ngp::visibility::seen_cells;
use crate::models::scene_output::SceneOutput;
use crate::train::memory::{MemoryEstimate, PER_ACTIVATION, PER_PARAMETER, mlp_params};

/// The finest hash grid a config may ask for (cells per axis); the vertex coordinates are
/// 32-bit, and instant-ngp's largest scenes use a few thousand.
pub const MAX_HASH_RESOLUTION: usize = 1 << 16;
/// The most hash levels (`model.ngp.levels`).
pub const MAX_LEVELS: usize = 32;
/// The largest `log2` of a level's table (`model.ngp.log2_table`: 2²⁴ rows).
pub const MAX_LOG2_TABLE: u32 = 24;
/// The finest occupancy grid (`model.ngp.grid_resolution`, cells per axis).
pub const MAX_GRID_RESOLUTION: usize = 512;
/// The most octaves of `encoding = "frequency"` (2¹⁵·π is as fine as f32 positions resolve).
pub const MAX_FREQUENCIES: usize = 16;

/// The config keys that size the ngp field's MLPs and NeRF-W's latents.
const MLP_KEYS: &str = "model.ngp.density_width, model.ngp.density_depth, model.ngp.geo_features, \
                        model.ngp.color_width, model.ngp.color_depth, model.nerfw.appearance_dim, \
                        model.nerfw.transient_dim, model.nerfw.transient_width, \
                        model.nerfw.transient_depth";

impl NgpModelConfig {
    /// The encoding's parameters (the hash table), the MLPs' (density, colour and NeRF-W's
    /// transient head) and the per-image latents', in f64. The MLPs (ngp/field.rs): density
    /// `E → [density_width] × density_depth → 1 + geo`, colour
    /// `1 + geo + 16 (SH) + appearance_dim → [color_width] × color_depth → 3`, the transient
    /// head `E + transient_dim → … → 5`, with `E` the encoding's width (`L·F` for the hash grid).
    fn param_parts(&self) -> (f64, f64, f64) {
        let fc = &self.field;
        let e = fc.encoding.output_dim() as f64;
        let table = fc.encoding.num_params() as f64;
        let w = &fc.nerfw;
        let geo = fc.geo_features as f64;
        let (dw, dd) = (fc.density_width as f64, fc.density_depth as f64);
        let (cw, cd) = (fc.color_width as f64, fc.color_depth as f64);
        let (images, adim, tdim) = (w.images as f64, w.appearance_dim as f64, w.transient_dim as f64);
        let (tw, td) = (w.transient_width.max(1) as f64, w.transient_depth as f64);
        let mut mlps = mlp_params(e, dw, dd, 1.0 + geo) + mlp_params(1.0 + geo + 16.0 + adim, cw, cd, 3.0);
        if w.transient_dim > 0 {
            mlps += mlp_params(e + tdim, tw, td, 5.0);
        }
        (table, mlps, images * (adim + tdim))
    }
}

impl MethodConfig for NgpModelConfig {
    type Method = NgpModel;
    const KIND: ModelKind = ModelKind::Ngp;

    fn validate(c: &RunConfig, checks: &Checks<'_>) -> Result<(), ConfigError> {
        let n = &c.model.ngp;
        let auto_at_least = |key: &str, v: Auto<usize>, min: usize| match v {
            Auto::Value(v) => checks.at_least(key, v, min),
            Auto::Auto => Ok(()),
        };
        auto_at_least("model.ngp.levels", n.levels, 1)?;
        if let Auto::Value(l) = n.levels
            && l > MAX_LEVELS
        {
            return Err(checks.bad("model.ngp.levels", format!("{l} must be at most {MAX_LEVELS}")));
        }
        for (key, v) in
            [("model.ngp.log2_table", n.log2_table), ("model.ngp.max_log2_table", Auto::Value(n.max_log2_table))]
        {
            if let Auto::Value(t) = v
                && !(10..=MAX_LOG2_TABLE).contains(&t)
            {
                return Err(checks.bad(key, format!("{t} must lie in 10..={MAX_LOG2_TABLE}")));
            }
        }
        if !(1..=MAX_FREQUENCIES).contains(&n.frequencies) {
            return Err(checks.bad(
                "model.ngp.frequencies",
                format!(
                    "{} must lie in 1..={MAX_FREQUENCIES} (2^15·π is as fine as f32 positions resolve)",
                    n.frequencies
                ),
            ));
        }
        checks.at_least("model.ngp.features_per_level", n.features_per_level, 1)?;
        checks.at_least("model.ngp.base_resolution", n.base_resolution, 1)?;
        auto_at_least("model.ngp.finest_resolution", n.finest_resolution, n.base_resolution)?;
        for (key, v) in [
            ("model.ngp.base_resolution", Auto::Value(n.base_resolution)),
            ("model.ngp.finest_resolution", n.finest_resolution),
        ] {
            if let Auto::Value(r) = v
                && r > MAX_HASH_RESOLUTION
            {
                return Err(checks.bad(key, format!("{r} must be at most {MAX_HASH_RESOLUTION} cells per axis")));
            }
        }
        auto_at_least("model.ngp.grid_resolution", n.grid_resolution, 1)?;
        if let Auto::Value(g) = n.grid_resolution
            && g > MAX_GRID_RESOLUTION
        {
            return Err(checks.bad("model.ngp.grid_resolution", format!("{g} must be at most {MAX_GRID_RESOLUTION}")));
        }
        for (key, v) in [
            ("model.ngp.density_width", n.density_width),
            ("model.ngp.color_width", n.color_width),
            ("model.ngp.grid_update_every", n.grid_update_every),
            ("model.ngp.max_samples", n.max_samples),
        ] {
            checks.at_least(key, v, 1)?;
        }
        if !(n.aabb.is_empty()
            || (n.aabb.len() == 6
                && (0..3).all(|a| n.aabb[a].is_finite() && n.aabb[a + 3].is_finite() && n.aabb[a] < n.aabb[a + 3])))
        {
            return Err(checks.bad(
                "model.ngp.aabb",
                format!("{:?} must be [] or [xmin, ymin, zmin, xmax, ymax, zmax] with min < max", n.aabb),
            ));
        }
        checks.positive("model.ngp.grid_threshold", f64::from(n.grid_threshold))?;
        if !(n.grid_decay > 0.0 && n.grid_decay <= 1.0) {
            return Err(checks.bad("model.ngp.grid_decay", format!("{} must lie in (0, 1]", n.grid_decay)));
        }
        if n.lazy_adam && c.model.kernels != Kernels::Fused {
            return Err(checks.bad(
                "model.ngp.lazy_adam",
                "needs model.kernels = \"fused\" (the lazy step is the fused Adam's)".into(),
            ));
        }
        if !(0.0..=1.0).contains(&n.grid_fraction) {
            return Err(checks.bad("model.ngp.grid_fraction", format!("{} must lie in [0, 1]", n.grid_fraction)));
        }
        if let Auto::Value(step) = n.step {
            checks.positive("model.ngp.step", f64::from(step))?;
        }
        if !(0.0..1.0).contains(&n.early_stop) {
            return Err(checks.bad("model.ngp.early_stop", format!("{} must lie in [0, 1)", n.early_stop)));
        }
        if n.contraction == Contraction::Mipnerf360 && c.data.kind == DataKind::Llff && c.data.ndc {
            return Err(checks.bad(
                "model.ngp.contraction",
                "\"mipnerf360\" contracts world space, and LLFF with data.ndc = true is already bounded \
                 (NDC): set data.ndc = false"
                    .to_owned(),
            ));
        }
        let pose = &c.train.pose;
        if pose.enabled {
            checks.positive("train.pose.lr", pose.lr)?;
            checks.positive("train.pose.lr_final_ratio", pose.lr_final_ratio)?;
            checks.at_least("train.pose.lr_decay_steps", pose.lr_decay_steps, 1)?;
            let why = if n.encoding != NgpEncoding::Hash {
                Some("the poses' gradient reaches them through the hash grid: set model.ngp.encoding = \"hash\"")
            } else if c.model.kernels != Kernels::Fused {
                Some("the fused hash kernel gives the sample positions their gradient: set model.kernels = \"fused\"")
            } else if c.data.kind == DataKind::Llff && c.data.ndc {
                Some("NDC rays are not camera rays: set data.ndc = false")
            } else if c.model.nerfw.transient_dim > 0 {
                Some("the transient field does not carry the pose gradient: set model.nerfw.transient_dim = 0")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(checks.bad("train.pose.enabled", format!("pose refinement cannot run here: {why}")));
            }
        }
        if !(0.0..=1.0).contains(&n.cone_angle) {
            return Err(checks.bad("model.ngp.cone_angle", format!("{} must lie in [0, 1]", n.cone_angle)));
        }
        if n.cone_angle > 0.0 && n.contraction == Contraction::None {
            return Err(checks.bad(
                "model.ngp.cone_angle",
                "cone stepping marches unbounded scenes: set model.ngp.contraction = \"mipnerf360\" (a bounded \
                 scene's step is fixed)"
                    .to_string(),
            ));
        }
        if !(n.distortion.is_finite() && n.distortion >= 0.0) {
            return Err(checks.bad("model.ngp.distortion", format!("{} must be a finite weight ≥ 0", n.distortion)));
        }
        if n.marcher == Marcher::Device {
            let why = if c.model.kernels == Kernels::Tensor {
                Some("the tensor kernels look the hash rows up from host positions: set model.kernels = \"fused\"")
            } else if n.contraction != Contraction::None {
                Some("an unbounded (contracted) scene marches on the host: set model.ngp.contraction = \"none\"")
            } else if c.model.nerfw.transient_dim > 0 {
                Some("the transient field's composite reads the samples on the host: set model.nerfw.transient_dim = 0")
            } else if n.distortion > 0.0 {
                Some("the distortion loss reads the host marcher's ray distances: set model.ngp.distortion = 0")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(checks
                    .bad("model.ngp.marcher", format!("\"device\" cannot run here: {why} (or marcher = \"auto\")")));
            }
        }
        Ok(())
    }

    fn memory(config: &RunConfig, train: &SceneSplit, m: &mut MemoryEstimate) {
        let c = NgpModelConfig::from_run(config, train);
        let n = &config.model.ngp;
        let batch = config.train.batch_size as f64;
        let (table, mlps, latents) = c.param_parts();
        if c.field.encoding.hash().is_some() {
            m.add(
                "the hash table",
                "model.ngp.levels, model.ngp.log2_table, model.ngp.features_per_level",
                table * PER_PARAMETER,
            );
        }
        let grid = (c.grid_resolution as f64).powi(3);
        m.add("the occupancy grid", "model.ngp.grid_resolution", grid * 5.0);
        m.add("the MLPs' parameters", MLP_KEYS, mlps * PER_PARAMETER);
        m.add(
            "the per-image latents",
            "model.nerfw.appearance_dim, model.nerfw.transient_dim",
            latents * PER_PARAMETER,
        );
        let fc = &c.field;
        let w = &fc.nerfw;
        let (e, geo) = (fc.encoding.output_dim() as f64, fc.geo_features as f64);
        let (dw, dd) = (fc.density_width as f64, fc.density_depth as f64);
        let (cw, cd) = (fc.color_width as f64, fc.color_depth as f64);
        let (adim, tdim) = (w.appearance_dim as f64, w.transient_dim as f64);
        let (tw, td) = (w.transient_width.max(1) as f64, w.transient_depth as f64);
        let samples = if n.sample_budget > 0 {
            n.sample_budget as f64 + n.max_samples as f64
        } else {
            batch * n.max_samples as f64
        };
        // Per sample: the encoding's own (the hash grid's 8 corners per level: row index,
        // weight and the features read), every MLP layer's input and output, the spherical
        // harmonics and the packed layout.
        let mut layers = e + dw * dd + 1.0 + geo + (1.0 + geo + 16.0 + adim) + cw * cd + 3.0;
        if w.transient_dim > 0 {
            layers += e + tdim + tw * td + 5.0;
        }
        let mut per_sample = fc.encoding.per_point_activations() + 2.0 * layers + 64.0;
        if config.train.pose.enabled {
            // Pose refinement: the samples rebuilt as tracked tensors (positions, rays' parts).
            per_sample += 16.0;
        }
        m.add(
            "one step's samples",
            &format!(
                "model.ngp.sample_budget (or train.batch_size × model.ngp.max_samples), model.ngp.levels, \
                 {MLP_KEYS}"
            ),
            samples * per_sample * PER_ACTIVATION,
        );
    }

    /// instant-ngp's `β₂ = 0.99, ε = 1e-15`: the hash grid's rows see sparse, bursty gradients.
    fn adam(config: &RunConfig) -> AdamSettings {
        let lazy = config.model.ngp.lazy_adam;
        AdamSettings { beta_1: 0.9, beta_2: 0.99, epsilon: 1e-15, kernels: config.model.kernels, lazy }
    }

    fn from_run(config: &RunConfig, train: &SceneSplit) -> Self {
        NgpModelConfig::from_run(config, train)
    }

    fn init(&self, device: &Device) -> NgpModel {
        NgpModelConfig::init(self, device)
    }

    fn num_params(&self) -> usize {
        let (table, mlps, latents) = self.param_parts();
        (table + mlps + latents) as usize
    }

    /// The bounds `validate` puts on `[model.ngp]`, on the resolved shape.
    fn check_shape(&self) -> Result<(), String> {
        let within = |what: &str, v: usize, lo: usize, hi: usize| {
            if (lo..=hi).contains(&v) { Ok(()) } else { Err(format!("{what} = {v} is outside {lo}..={hi}")) }
        };
        // The MLPs' and the table's sizes are parameters: the parameter count bounds them.
        within("grid_resolution", self.grid_resolution, 1, MAX_GRID_RESOLUTION)?;
        if !(self.step.is_finite() && self.step > 0.0) {
            return Err(format!("step = {} is not a positive length", self.step));
        }
        match &self.field.encoding {
            SpatialEncodingConfig::Hash(h) => {
                within("hash levels", h.levels, 1, MAX_LEVELS)?;
                within("hash features", h.features, 1, 1024)?;
                within("hash log2_table", h.log2_table as usize, 1, MAX_LOG2_TABLE as usize)?;
                within("hash base_resolution", h.base_resolution, 1, MAX_HASH_RESOLUTION)?;
                within("hash finest_resolution", h.finest_resolution, 1, MAX_HASH_RESOLUTION)
            }
            SpatialEncodingConfig::Frequency(c) => within("frequencies", c.frequencies, 1, MAX_FREQUENCIES),
        }
    }

    fn describe(&self) -> Option<String> {
        self.sizing.map(|s| {
            format!(
                "ngp: scene box spans {:.0} px; {}; occupancy grid {}³; step {:.4}",
                s.box_pixels,
                self.field.encoding.describe(),
                s.grid_resolution,
                s.step
            )
        })
    }
}

impl SceneMethod for NgpModel {
    type Config = NgpModelConfig;

    fn shape(&self) -> NgpModelConfig {
        self.config.clone()
    }

    fn render_rays(
        &self,
        rays: &RayBatchCpu,
        _device: &Device,
        options: &ForwardOptions,
        rng: Option<&mut Rng>,
    ) -> SceneOutput {
        let out = self.forward(rays, options, rng);
        SceneOutput {
            render: out.render,
            coarse: None,
            rays: out.rays,
            samples: out.samples,
            marched: out.marched,
            transient: out.transient,
            regulariser: out.regulariser,
        }
    }

    /// The training hook before step `step`: an occupancy grid update every
    /// `grid_update_every` steps (drawing from `rng`), and the step's forward options. Early
    /// termination costs a gradient-free density pass: it runs while it pays (it culled ≥ 20 %
    /// of the samples the last time) and probes every 8 steps otherwise. With NeRF-W, the first
    /// `transient_warmup` steps train the static field alone.
    fn before_step(&mut self, step: usize, config: &RunConfig, rng: &mut Rng) -> ForwardOptions {
        let n = &config.model.ngp;
        if step.is_multiple_of(n.grid_update_every.max(1)) {
            let fraction = self.grid.capped_fraction(n.grid_fraction, n.grid_max_random);
            self.update_occupancy(rng, n.grid_warmup, fraction);
        }
        let static_only = step < config.model.nerfw.transient_warmup;
        ForwardOptions {
            sample_budget: n.sample_budget,
            early_stop: self.culled >= 0.2 || step.is_multiple_of(8),
            appearance: if static_only { Appearance::PerImageStatic } else { Appearance::PerImage },
            train_poses: self.pose.is_some(),
        }
    }

    /// The training hook after the forward pass: what early termination culled of the
    /// samples it marched, if it ran.
    fn after_forward(&mut self, options: &ForwardOptions, out: &SceneOutput) {
        if options.early_stop {
            self.culled = 1.0 - out.samples as f64 / out.marched.max(1) as f64;
        }
    }

    /// The occupancy grid (densities as a blob, its update count) and `culled`.
    fn state(&self) -> ModelState {
        let mut s = ModelState::default();
        s.values.insert(OCCUPANCY_UPDATES.into(), self.grid.updates as f64);
        s.values.insert(CULLED.into(), self.culled);
        s.blobs.insert(OCCUPANCY.into(), self.grid.density_bytes());
        s
    }

    /// Restores what [`state`](Self::state) saved.
    fn restore_state(&mut self, state: &ModelState) -> Result<(), StateError> {
        let updates = state.value(OCCUPANCY_UPDATES)?;
        self.grid.restore(state.blob(OCCUPANCY)?, updates as usize).ok_or_else(|| StateError::Mismatch {
            name: OCCUPANCY.into(),
            reason: format!("it does not hold a {}³ occupancy grid", self.grid.resolution),
        })?;
        self.culled = state.value(CULLED)?;
        Ok(())
    }

    fn render_sample_budget(&self) -> usize {
        NgpModel::render_sample_budget(self)
    }

    /// With `model.ngp.cull_unseen`, the occupancy cells no training camera sees are marked
    /// unseen (`models/ngp/visibility.rs`). A training choice, not part of the model's shape:
    /// a resume marks them as its config says.
    fn prepare(&mut self, config: &RunConfig, train: &SceneSplit) {
        if config.model.ngp.cull_unseen {
            let cameras: Vec<nerf_data::Camera> = train.frames.iter().map(|f| f.camera.clone()).collect();
            let seen = seen_cells(&self.grid, self.contraction().as_ref(), &cameras);
            self.grid.mark_unseen(&seen);
        }
    }

    /// The static field's densities.
    fn density_at(&self, points: &[f32], _device: &Device) -> Option<Vec<f32>> {
        Some(NgpModel::density_at(self, points))
    }

    /// 0 where the occupancy grid is empty: the renderer never samples there, so whatever the
    /// hash grid holds in those cells was never trained and never shows (the floaters it
    /// would otherwise mesh). Only the points in occupied cells go through the field.
    fn export_density(&self, points: &[f32], _device: &Device) -> Option<Vec<f32>> {
        let occupied: Vec<bool> =
            points.chunks_exact(3).map(|p| self.grid.is_occupied(self.field_position([p[0], p[1], p[2]]))).collect();
        let kept: Vec<f32> =
            points.chunks_exact(3).zip(&occupied).filter(|(_, o)| **o).flat_map(|(p, _)| p.iter().copied()).collect();
        let mut sigma = NgpModel::density_at(self, &kept).into_iter();
        Some(occupied.iter().map(|&o| if o { sigma.next().unwrap_or(0.0) } else { 0.0 }).collect())
    }

    fn field_box(&self) -> Option<Aabb> {
        Some(self.grid.aabb)
    }

    fn appearance(&self) -> Option<&LatentTable> {
        self.field.appearance.as_ref()
    }

    fn latent_images(&self) -> Option<usize> {
        Some(self.config.field.nerfw.images).filter(|n| *n > 0)
    }

    /// The pose corrections (`[train.pose]`), at their own rate and schedule.
    fn param_groups(&self, config: &RunConfig) -> Vec<ParamGroup> {
        let p = &config.train.pose;
        self.pose
            .iter()
            .map(|pose| ParamGroup {
                name: "pose".into(),
                params: vec![pose.corrections.id],
                schedule: GroupSchedule {
                    lr: p.lr,
                    final_ratio: p.lr_final_ratio,
                    decay_steps: p.lr_decay_steps,
                    warmup_steps: p.warmup_steps,
                },
            })
            .collect()
    }
}
