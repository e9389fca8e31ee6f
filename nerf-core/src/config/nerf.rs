//! `[model.nerf]`: the NeRF model.

use serde::{Deserialize, Serialize};

use crate::field::activation::DensityActivation;
use crate::kernels::Kernels;
use crate::render::sampler::Spacing;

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
    /// The old spelling of `model.kernels`, read for this release only: the loader moves it to
    /// `model.kernels` before the config is built, so it is always `None` here and never written.
    #[serde(default, skip_serializing, rename = "kernels")]
    pub old_kernels: Option<Kernels>,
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
            old_kernels: None,
        }
    }
}
