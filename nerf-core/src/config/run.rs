//! The top level of a run config: `extends`, `backend`, `seed` and the tables.

use serde::{Deserialize, Serialize};

use nerf_data::DataSection;

use crate::config::eval::EvalSection;
use crate::config::model::ModelSection;
use crate::config::train::TrainSection;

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

nerf_data::display_as_config_name!(Backend);

/// A whole run: `extends` (handled by the loader), backend, seed and the sections.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[derive(Default)]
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
