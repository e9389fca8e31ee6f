//! The config schema. Every field has a default (filled by serde for absent keys), unknown
//! keys are rejected, and `RunConfig::default()` serialised is the list of valid keys.

use serde::{Deserialize, Serialize};

use super::Auto;

use crate::{Activation, Background, DensityActivation, OutputActivation, Spacing};

/// Which Burn backend runs the model, chosen at runtime (`backend = "..."`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Backend {
    /// Burn's pure-Rust CPU backend (the fastest CPU backend here).
    #[default]
    Flex,
    /// burn-ndarray (CPU; deprecated upstream in favour of flex, kept for comparisons).
    Ndarray,
    /// wgpu: a GPU through Vulkan/Metal/DX12, or the CPU through Mesa's lavapipe.
    Wgpu,
}

impl Backend {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Flex => "flex",
            Self::Ndarray => "ndarray",
            Self::Wgpu => "wgpu",
        }
    }
}

/// A whole run: `extends` (handled by the loader), backend, seed and the sections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunConfig {
    /// A preset this file overrides, relative to this file. Resolved by the loader; never
    /// written to the resolved config.
    #[serde(skip_serializing)]
    pub extends: String,
    pub backend: Backend,
    /// Seeds every random draw: weights, Fourier features, batches.
    pub seed: u64,
    pub data: DataSection,
    pub model: ModelSection,
    pub train: TrainSection,
    pub eval: EvalSection,
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            extends: String::new(),
            backend: Backend::default(),
            seed: 0,
            data: DataSection::default(),
            model: ModelSection::default(),
            train: TrainSection::default(),
            eval: EvalSection::default(),
        }
    }
}

/// The data kinds of the CLI contract.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum DataKind {
    /// A 2D image (PNG/JPEG at `path`, or the embedded procedural image).
    #[default]
    Image,
    Blender,
    InstantNgp,
    Llff,
    Procedural,
}

impl DataKind {
    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Image => "image",
            Self::Blender => "blender",
            Self::InstantNgp => "instant-ngp",
            Self::Llff => "llff",
            Self::Procedural => "procedural",
        }
    }
}

/// `[data]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DataSection {
    pub kind: DataKind,
    /// File or folder; empty selects the embedded default. Relative paths are taken from the
    /// working directory.
    pub path: String,
    /// Side in pixels of the embedded procedural image (used when `path` is empty).
    pub image_size: usize,
    /// Which pixels an image fit trains on; the rest are held out for validation.
    pub holdout: Holdout,
    /// Colour composited behind transparent pixels and rendered where rays end empty.
    pub background: Background,
    /// Integer downscale of scene images on load (area filter); 1 = full size.
    pub downscale: usize,
    /// Skip frames whose image file is missing (with a warning) instead of failing.
    pub skip_missing: bool,
    /// instant-ngp and LLFF: frame `i` is held out when `i % holdout_every == 0`.
    pub holdout_every: usize,
    /// LLFF: when > 0, the N cameras farthest from the mean camera centre are held out
    /// instead (views outside the training baseline).
    pub holdout_outer: usize,
    /// LLFF: read `images_<llff_factor>` (1 reads `images`).
    pub llff_factor: usize,
    /// LLFF: normalised device coordinates (forward-facing scenes).
    pub ndc: bool,
    /// Procedural scene: training views (val/test get `val_views`).
    pub views: usize,
    pub val_views: usize,
    /// A seeded "wild" transform of the training images (NeRF in the Wild experiments).
    pub wild: WildSection,
}

/// `[data.wild]`: per-image exposure, white balance and tone changes, and striped occluders
/// pasted into some **training** images (val/test are never changed). The transform is
/// `nerf_data::WildChange` (documented there); `nerf-cli wild` writes the same data to disk.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WildSection {
    pub enabled: bool,
    /// Seeds the transform (independent of the run's `seed`).
    pub seed: u64,
    /// Probability that a training image gets occluders.
    pub occluded_fraction: f32,
    /// Occluders per occluded image: 1 ..= this.
    pub max_occluders: usize,
    /// Occluder half-size range, fractions of the image's smaller side.
    pub occluder_size: [f32; 2],
    /// Exposure gain 2^u, u ~ U(−stops, stops).
    pub exposure_stops: f32,
    /// Per-channel gain exp(u), u ~ U(−white_balance, white_balance).
    pub white_balance: f32,
    /// Gamma exp(u), u ~ U(−ln(1 + tone), ln(1 + tone)).
    pub tone: f32,
}

impl Default for WildSection {
    fn default() -> Self {
        let o = nerf_data::WildOptions::default();
        Self {
            enabled: false,
            seed: o.seed,
            occluded_fraction: o.occluded_fraction,
            max_occluders: o.max_occluders,
            occluder_size: o.occluder_size,
            exposure_stops: o.exposure_stops,
            white_balance: o.white_balance,
            tone: o.tone,
        }
    }
}

impl WildSection {
    /// The generator's options.
    pub fn options(&self) -> nerf_data::WildOptions {
        nerf_data::WildOptions {
            seed: self.seed,
            occluded_fraction: self.occluded_fraction,
            max_occluders: self.max_occluders,
            occluder_size: self.occluder_size,
            exposure_stops: self.exposure_stops,
            white_balance: self.white_balance,
            tone: self.tone,
        }
    }
}

impl Default for DataSection {
    fn default() -> Self {
        Self {
            kind: DataKind::Image,
            path: String::new(),
            image_size: 64,
            holdout: Holdout::None,
            background: Background::White,
            downscale: 1,
            skip_missing: false,
            holdout_every: 8,
            holdout_outer: 0,
            llff_factor: 8,
            ndc: true,
            views: 24,
            val_views: 8,
            wild: WildSection::default(),
        }
    }
}

/// `[data] holdout`: the train/validation split of an image's pixels.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Holdout {
    /// Train on every pixel and validate on every pixel (memorisation).
    #[default]
    None,
    /// Train on pixels with even row and even column (¼ of them, Tancik et al.'s protocol);
    /// validate on the other ¾ (generalisation between the training pixels).
    Grid,
}

impl Holdout {
    /// Whether pixel `(row, col)` is a training pixel.
    pub fn is_train(self, row: usize, col: usize) -> bool {
        match self {
            Self::None => true,
            Self::Grid => row % 2 == 0 && col % 2 == 0,
        }
    }
}

/// Which model `nerf-cli fit` trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// A coordinate MLP (encoding + MLP), e.g. for the 2D image fit.
    #[default]
    Mlp,
    /// NeRF: coarse + fine fields, stratified and importance sampling, volume rendering
    /// (`[model.nerf]`).
    Nerf,
    /// instant-ngp: a multiresolution hash encoding with tiny MLPs, an occupancy grid and ray
    /// marching with empty-space skipping and early termination (`[model.ngp]`).
    Ngp,
    /// A multiplane image (Stereo Magnification): RGBA planes at fixed depths in a reference
    /// camera, warped by homographies and over-composited (`[model.mpi]`).
    Mpi,
}

/// `[model.nerf]`: the NeRF model (used with `model.kind = "nerf"`). Defaults are the paper's.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NerfSection {
    pub position_frequencies: usize,
    pub direction_frequencies: usize,
    pub width: usize,
    pub depth: usize,
    /// Trunk layers (0-based) after which the encoded position is concatenated again.
    pub skips: Vec<usize>,
    pub color_width: usize,
    pub density_activation: DensityActivation,
    /// Stratified samples per ray.
    pub coarse_samples: usize,
    /// Importance samples per ray for the fine field (0 = coarse only).
    pub fine_samples: usize,
    pub spacing: Spacing,
    /// Std of noise added to raw density in training.
    pub raw_noise_std: f32,
}

impl Default for NerfSection {
    fn default() -> Self {
        Self {
            position_frequencies: 10,
            direction_frequencies: 4,
            width: 256,
            depth: 8,
            skips: vec![4],
            color_width: 128,
            density_activation: DensityActivation::Relu,
            coarse_samples: 64,
            fine_samples: 128,
            spacing: Spacing::Depth,
            raw_noise_std: 0.0,
        }
    }
}

impl ModelKind {
    /// Whether this model is fitted to a posed scene (NeRF, NGP) rather than an image.
    pub fn is_scene(self) -> bool {
        matches!(self, Self::Nerf | Self::Ngp | Self::Mpi)
    }

    /// The config spelling.
    pub fn name(self) -> &'static str {
        match self {
            Self::Mlp => "mlp",
            Self::Nerf => "nerf",
            Self::Ngp => "ngp",
            Self::Mpi => "mpi",
        }
    }
}

/// `[model.ngp]`: the instant-ngp model (used with `model.kind = "ngp"`). `"auto"` values follow
/// from the scene box and the training images' resolution (see `NgpModelConfig::from_run`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NgpSection {
    /// Hash levels L.
    pub levels: Auto<usize>,
    /// Features per level F.
    pub features_per_level: usize,
    /// log2 of the largest per-level table; auto = enough for the finest level, at most
    /// `max_log2_table`.
    pub log2_table: Auto<u32>,
    pub max_log2_table: u32,
    /// Coarsest grid resolution N_min.
    pub base_resolution: usize,
    /// Finest grid resolution N_max.
    pub finest_resolution: Auto<usize>,
    pub geo_features: usize,
    pub density_width: usize,
    pub density_depth: usize,
    pub color_width: usize,
    pub color_depth: usize,
    pub density_activation: DensityActivation,
    /// The box the encoding and the occupancy grid cover: `[]` = the scene's box, or
    /// `[xmin, ymin, zmin, xmax, ymax, zmax]`.
    pub aabb: Vec<f32>,
    /// Occupancy grid cells per axis.
    pub grid_resolution: Auto<usize>,
    /// Optical thickness per marching step above which a cell is occupied (instant-ngp: 0.01).
    pub grid_threshold: f32,
    pub grid_decay: f32,
    /// Steps between occupancy grid updates.
    pub grid_update_every: usize,
    /// Updates that evaluate every cell before switching to occupied + random cells.
    pub grid_warmup: usize,
    /// Fraction of the other cells evaluated per update after the warm-up.
    pub grid_fraction: f64,
    /// Marching step in world units; auto = half an occupancy cell.
    pub step: Auto<f32>,
    pub max_samples: usize,
    /// Early ray termination: samples after the transmittance falls below this are dropped
    /// (0 = off).
    pub early_stop: f32,
    /// Samples per training batch: rays are added (up to `train.batch_size`) until it is
    /// reached. 0 = always `train.batch_size` rays.
    pub sample_budget: usize,
}

impl Default for NgpSection {
    fn default() -> Self {
        Self {
            levels: Auto::Auto,
            features_per_level: 2,
            log2_table: Auto::Auto,
            max_log2_table: 19,
            base_resolution: 16,
            finest_resolution: Auto::Auto,
            geo_features: 15,
            density_width: 64,
            density_depth: 1,
            color_width: 64,
            color_depth: 2,
            density_activation: DensityActivation::TruncExp,
            aabb: Vec::new(),
            grid_resolution: Auto::Auto,
            grid_threshold: 0.01,
            grid_decay: 0.6,
            grid_update_every: 8,
            grid_warmup: 4,
            grid_fraction: 0.25,
            step: Auto::Auto,
            max_samples: 1024,
            early_stop: 1e-4,
            sample_budget: 65536,
        }
    }
}

/// What the trainer does when the loss or a gradient is not finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DivergencePolicy {
    /// Stop with an error naming the step; the last good checkpoint is kept.
    #[default]
    Stop,
    /// Return to the last good state (the last checkpoint, or the start), halve the learning
    /// rate and go on; stop after 3 rollbacks.
    Rollback,
}

/// `[model]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    pub kind: ModelKind,
    /// Units per hidden layer.
    pub width: usize,
    /// Hidden layers.
    pub depth: usize,
    pub activation: Activation,
    pub output_activation: OutputActivation,
    pub encoding: EncodingSection,
    pub nerf: NerfSection,
    pub ngp: NgpSection,
    pub wild: WildModelSection,
    pub mpi: MpiSection,
}

/// `[model.mpi]`: the multiplane image (used with `model.kind = "mpi"`; see
/// `nerf-core/src/mpi_geometry.rs` for the conventions). `"auto"` values follow from the
/// training cameras and the scene's depth bounds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MpiSection {
    /// Planes D (the paper: 32).
    pub planes: usize,
    /// Texture size in texels; auto = the reference image grown by `padding` on each side.
    pub width: Auto<usize>,
    pub height: Auto<usize>,
    /// Extra texture on each side, as a fraction of the reference image (views beside the
    /// reference camera look past its border).
    pub padding: f32,
    /// Depths of the nearest and farthest plane (world units, before NDC); auto = the scene's
    /// depth bounds (LLFF: 0.9 × the nearest bound, the farthest bound).
    pub near: Auto<f32>,
    pub far: Auto<f32>,
    /// `"over"` (back-to-front over operator, the paper's) or `"volume"` (the same planes as
    /// densities through the volume renderer; equal up to rounding).
    pub compositing: crate::Compositing,
    /// The farthest plane is opaque.
    pub opaque_back: bool,
    /// Weight of the total-variation term on the texels read (0 = off).
    pub tv_weight: f32,
    /// `nerf-cli stereo`: channels of the UNet's first level.
    pub net_width: usize,
    /// `nerf-cli stereo`: triplets are drawn among this many training cameras nearest to the
    /// reference.
    pub net_neighbours: usize,
}

impl Default for MpiSection {
    fn default() -> Self {
        Self {
            planes: 32,
            width: Auto::Auto,
            height: Auto::Auto,
            padding: 0.1,
            near: Auto::Auto,
            far: Auto::Auto,
            compositing: crate::Compositing::Over,
            opaque_back: true,
            tv_weight: 0.0,
            net_width: 16,
            net_neighbours: 4,
        }
    }
}

/// `[model.wild]`: NeRF in the Wild (Martin-Brualla et al. 2021) on the `ngp` model. A
/// per-training-image appearance latent feeds the colour MLP only (NeRF-A); a transient head
/// gives each training image its own density, colour and uncertainty β (NeRF-W). Both off by
/// default (0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WildModelSection {
    /// Appearance latent size (the paper: 48; 0 = none).
    pub appearance_dim: usize,
    /// Transient latent size (the paper: 16; 0 = no transient head).
    pub transient_dim: usize,
    /// The transient MLP: hidden units and layers.
    pub transient_width: usize,
    pub transient_depth: usize,
    /// β_min added to the rendered uncertainty: the colour error below which a pixel is not
    /// treated as transient (the paper: 0.03; measured too low for CPU budgets, see
    /// configs/README.md).
    pub beta_min: f32,
    /// λ_u on the mean transient density (the paper: 0.01).
    pub transient_density_weight: f32,
    /// Training steps with the static field alone (plain MSE) before the transient field and
    /// the β-weighted loss start: without it the fresh transient fog and a large β̂ won before
    /// any geometry formed (measured with β_min = 0.03, see `transient_head`).
    pub transient_warmup: usize,
}

impl Default for WildModelSection {
    fn default() -> Self {
        Self {
            appearance_dim: 0,
            transient_dim: 0,
            transient_width: 64,
            transient_depth: 2,
            beta_min: 0.2,
            transient_density_weight: 0.01,
            transient_warmup: 100,
        }
    }
}

impl Default for ModelSection {
    fn default() -> Self {
        Self {
            kind: ModelKind::Mlp,
            width: 128,
            depth: 3,
            activation: Activation::Relu,
            output_activation: OutputActivation::Sigmoid,
            encoding: EncodingSection::default(),
            nerf: NerfSection::default(),
            ngp: NgpSection::default(),
            wild: WildModelSection::default(),
            mpi: MpiSection::default(),
        }
    }
}

/// `[model.encoding] kind`
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum EncodingKind {
    /// Identity: the naive MLP.
    None,
    /// NeRF positional encoding, `L = num_frequencies` octaves of π.
    #[default]
    Frequency,
    /// Gaussian random Fourier features, `num_features` frequencies of scale `scale`.
    Gaussian,
}

/// `[model.encoding]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EncodingSection {
    pub kind: EncodingKind,
    /// Octaves L of the frequency encoding.
    pub num_frequencies: usize,
    /// Prepend the raw input (frequency and gaussian).
    pub include_input: bool,
    /// Random frequencies m of the gaussian encoding (2m features).
    pub num_features: usize,
    /// σ of the gaussian encoding.
    pub scale: f64,
}

impl Default for EncodingSection {
    fn default() -> Self {
        Self {
            kind: EncodingKind::Frequency,
            num_frequencies: 8,
            include_input: true,
            num_features: 128,
            scale: 10.0,
        }
    }
}

/// `[train]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainSection {
    /// Optimizer steps.
    pub steps: usize,
    /// Adam learning rate at step 0.
    pub lr: f64,
    /// Learning rate after `lr_decay_steps` steps divided by `lr`: `lr·ratio^(step/decay_steps)`
    /// (exponential decay as in NeRF; 1 = constant).
    pub lr_final_ratio: f64,
    /// Steps over which the learning rate falls by `lr_final_ratio`; 0 = `steps`. Set it to
    /// keep the schedule when a resumed run extends `steps`.
    pub lr_decay_steps: usize,
    /// Samples (pixels or rays) per step; 0 = all pixels of the image.
    pub batch_size: usize,
    /// Wall-clock budget in seconds; 0 = none. Training stops when it is reached and still
    /// writes its final checkpoint and summary.
    pub max_seconds: f64,
    /// Log a metrics line every this many steps.
    pub log_every: usize,
    /// Write a checkpoint every this many steps (0 = only at the end).
    pub checkpoint_every: usize,
    /// Scenes: draw rays from the central `precrop_fraction` of each image for the first
    /// `precrop_steps` steps (the known fix for NeRF collapsing to the background on lego).
    pub precrop_steps: usize,
    pub precrop_fraction: f32,
    /// Non-finite loss or gradients: `"stop"` or `"rollback"`.
    pub divergence: DivergencePolicy,
}

impl Default for TrainSection {
    fn default() -> Self {
        Self {
            steps: 1000,
            lr: 5e-3,
            lr_final_ratio: 1.0,
            batch_size: 0,
            max_seconds: 0.0,
            log_every: 25,
            checkpoint_every: 0,
            lr_decay_steps: 0,
            precrop_steps: 0,
            precrop_fraction: 0.5,
            divergence: DivergencePolicy::Stop,
        }
    }
}

impl TrainSection {
    /// The learning rate at `step` (0-based): `lr · lr_final_ratio^(step / decay)`, with
    /// `decay = lr_decay_steps`, or `steps − 1` when that is 0 (so the last step has
    /// `lr · lr_final_ratio`).
    pub fn learning_rate(&self, step: usize) -> f64 {
        let decay = if self.lr_decay_steps > 0 { self.lr_decay_steps } else { self.steps.saturating_sub(1).max(1) };
        self.lr * self.lr_final_ratio.powf(step as f64 / decay as f64)
    }
}

/// `[eval]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSection {
    /// Validate every this many steps (0 = only at the end).
    pub every: usize,
    /// Scenes: validation images rendered at each validation (evenly spaced through the val
    /// split; 0 = all). `nerf-cli eval` always renders the whole split.
    pub val_images: usize,
    /// Rays per forward pass when rendering whole images (bounds memory).
    pub chunk: usize,
    /// Also validate once training time (seconds, validation excluded) passes each of these
    /// (ascending): the bench's log-spaced evaluation points.
    pub at_seconds: Vec<f64>,
    /// Which appearance latent scores a held-out image (models with `[model.wild]`
    /// appearance): `"mean"` or `"left-half"` (NeRF-W's protocol).
    pub appearance: EvalAppearance,
    /// `"left-half"`: Adam steps and learning rate of the latent fit, rays per step.
    pub appearance_steps: usize,
    pub appearance_lr: f64,
    pub appearance_rays: usize,
}

/// `[eval] appearance`
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum EvalAppearance {
    /// The mean of the training images' latents; every pixel is scored.
    #[default]
    Mean,
    /// A latent fitted (model frozen) on the left half of each image, which is then scored on
    /// its right half only; models without latents are scored on the right half too.
    LeftHalf,
}

impl Default for EvalSection {
    fn default() -> Self {
        Self {
            every: 250,
            val_images: 2,
            chunk: 4096,
            at_seconds: Vec::new(),
            appearance: EvalAppearance::Mean,
            appearance_steps: 64,
            appearance_lr: 0.05,
            appearance_rays: 1024,
        }
    }
}

impl EvalSection {
    /// Whether a validation is due after a step: every `every` steps, or when `train_seconds`
    /// has passed the next of `at_seconds` (`next` indexes it and is advanced).
    pub fn due(&self, step: usize, train_seconds: f64, next: &mut usize) -> bool {
        let mut due = self.every > 0 && step % self.every == 0;
        while *next < self.at_seconds.len() && train_seconds >= self.at_seconds[*next] {
            *next += 1;
            due = true;
        }
        due
    }
}
