//! The config schema. Every field has a default (filled by serde for absent keys), unknown
//! keys are rejected, and `RunConfig::default()` serialised is the list of valid keys.

use serde::{Deserialize, Serialize};

use crate::{Activation, Background, OutputActivation};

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
    /// LLFF: read `images_<llff_factor>` (1 reads `images`).
    pub llff_factor: usize,
    /// LLFF: normalised device coordinates (forward-facing scenes).
    pub ndc: bool,
    /// Procedural scene: training views (val/test get `val_views`).
    pub views: usize,
    pub val_views: usize,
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
            llff_factor: 8,
            ndc: true,
            views: 24,
            val_views: 8,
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
    /// Learning rate at the last step divided by `lr` (exponential decay; 1 = constant).
    pub lr_final_ratio: f64,
    /// Samples (pixels or rays) per step; 0 = all pixels of the image.
    pub batch_size: usize,
    /// Wall-clock budget in seconds; 0 = none. Training stops when it is reached and still
    /// writes its final checkpoint and summary.
    pub max_seconds: f64,
    /// Log a metrics line every this many steps.
    pub log_every: usize,
    /// Write a checkpoint every this many steps (0 = only at the end).
    pub checkpoint_every: usize,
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
        }
    }
}

/// `[eval]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSection {
    /// Validate every this many steps (0 = only at the end).
    pub every: usize,
}

impl Default for EvalSection {
    fn default() -> Self {
        Self { every: 250 }
    }
}
