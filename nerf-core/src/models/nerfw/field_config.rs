//! The NeRF-W part of the ngp field's configuration, as checkpoints store it.

use serde::{Deserialize, Serialize};

/// NeRF-W's additions to the field; all sizes 0 is plain instant-ngp (and what checkpoints
/// written before NeRF-W existed read as).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(default)]
pub struct NerfwFieldConfig {
    /// Training images (rows of the latent tables).
    pub images: usize,
    pub appearance_dim: usize,
    pub transient_dim: usize,
    pub transient_width: usize,
    pub transient_depth: usize,
    /// Added to the rendered uncertainty.
    pub beta_min: f32,
    /// λ_u on the mean transient density.
    pub transient_density_weight: f32,
}
