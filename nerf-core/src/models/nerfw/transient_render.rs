//! The transient side of a NeRF-W render, as a scene model returns it.

use burn::prelude::*;

use crate::render::volume::RenderOutput;

/// The transient side of a NeRF-W render.
#[derive(Debug, Clone)]
pub struct TransientRender {
    /// `[rays]` rendered uncertainty β̂ (β_min included).
    pub beta: Tensor<1>,
    /// `[samples]` transient densities (their mean is regularised).
    pub sigma: Tensor<1>,
    /// Each field alone (renders only: `forward` without `rng`).
    pub static_only: Option<RenderOutput>,
    pub transient_only: Option<RenderOutput>,
    /// λ_u of the config.
    pub density_weight: f32,
}
