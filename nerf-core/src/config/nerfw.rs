//! `[model.nerfw]` (formerly `[model.wild]`): NeRF in the Wild on the ngp model.

use serde::{Deserialize, Serialize};

/// `[model.nerfw]`: NeRF in the Wild (Martin-Brualla et al. 2021) on the `ngp` model. A
/// per-training-image appearance latent feeds the colour MLP only (NeRF-A); a transient head
/// gives each training image its own density, colour and uncertainty β (NeRF-W). Both off by
/// default (0).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NerfwSection {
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
    /// any geometry formed (measured with β_min = 0.03, see `models/nerfw/transient_head.rs`).
    pub transient_warmup: usize,
}

impl Default for NerfwSection {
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
