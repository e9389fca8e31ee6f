//! The optimiser each scene model trains with.

use burn::optim::{AdamConfig, ModuleOptimizer};

use crate::config::{ModelKind, RunConfig};

/// The optimiser for `config`'s model: Adam with Burn's defaults for NeRF, and instant-ngp's
/// `β₂ = 0.99, ε = 1e-15` for the hash grid (whose rows see sparse, bursty gradients).
pub fn optimizer(config: &RunConfig) -> ModuleOptimizer {
    match config.model.kind {
        ModelKind::Ngp => AdamConfig::new().with_beta_2(0.99).with_epsilon(1e-15).init(),
        ModelKind::Nerf | ModelKind::Mpi | ModelKind::Mlp => AdamConfig::new().init(),
    }
}
