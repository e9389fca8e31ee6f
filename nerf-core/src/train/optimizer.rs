//! The optimiser each scene model trains with.

use burn::optim::{AdamConfig, AdamState, AdaptiveMomentumState, LearningRate, ModuleOptimizer, Optimizer};
use burn::prelude::*;

use crate::config::{ModelKind, RunConfig};
use crate::kernels::Kernels;
use crate::kernels::adam::{AdamStep, adam_step};

/// The optimiser for `config`'s model: Adam with Burn's defaults for NeRF, and instant-ngp's
/// `β₂ = 0.99, ε = 1e-15` for the hash grid (whose rows see sparse, bursty gradients). With
/// the model's `kernels = "fused"` each parameter's step is the one-pass op of
/// `kernels/adam.rs` ([`FusedAdam`]); with `"tensor"`, Burn's `Adam`. Both keep Burn's
/// `AdamState`, so an optimiser checkpoint resumes under either.
pub fn optimizer(config: &RunConfig) -> ModuleOptimizer {
    let (beta_2, epsilon, kernels) = match config.model.kind {
        ModelKind::Ngp => (0.99, 1e-15, config.model.ngp.kernels),
        ModelKind::Nerf => (0.999, 1e-5, config.model.nerf.kernels),
        ModelKind::Mpi | ModelKind::Mlp => (0.999, 1e-5, Kernels::Tensor),
    };
    match kernels {
        Kernels::Fused => ModuleOptimizer::from(FusedAdam { beta_1: 0.9, beta_2, epsilon }),
        Kernels::Tensor => AdamConfig::new().with_beta_2(beta_2).with_epsilon(epsilon).init(),
    }
}

/// Adam (no weight decay, no AMSGrad) with each parameter's step fused into one pass
/// ([`adam_step`]); its state is Burn's [`AdamState`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedAdam {
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
}

impl Optimizer for FusedAdam {
    type State<const D: usize> = AdamState<D>;

    fn step<const D: usize>(
        &self,
        lr: LearningRate,
        tensor: Tensor<D>,
        grad: Tensor<D>,
        state: Option<Self::State<D>>,
    ) -> (Tensor<D>, Option<Self::State<D>>) {
        // Zero moments at the first step give Burn's first step exactly (`β·0 + x = x`).
        let (time, moment_1, moment_2) = match state {
            Some(AdamState { momentum: m }) => (m.time, m.moment_1, m.moment_2),
            None => (0, grad.zeros_like(), grad.zeros_like()),
        };
        let step =
            AdamStep { lr: lr as f32, beta_1: self.beta_1, beta_2: self.beta_2, epsilon: self.epsilon, time: time + 1 };
        let (tensor, moment_1, moment_2) = adam_step(tensor, grad, moment_1, moment_2, step);
        (tensor, Some(AdamState::new(AdaptiveMomentumState::new(step.time, moment_1, moment_2))))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}
