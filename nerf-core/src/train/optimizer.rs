//! The optimiser each scene model trains with.

use burn::optim::{
    AdamConfig, AdamState, AdaptiveMomentumState, GradientsParams, LearningRate, ModuleOptimizer, Optimizer,
};
use burn::prelude::*;
use burn::tensor::Gradients;

use crate::config::RunConfig;
use crate::kernels::Kernels;
use crate::kernels::adam::{AdamStep, adam_step};
use crate::models::{AdamSettings, ParamGroup, SceneModelConfig};

/// The optimiser for `config`'s model: Adam with the settings its method asks for
/// ([`MethodConfig::adam`](crate::models::MethodConfig::adam): Burn's defaults for NeRF and
/// the MPI, instant-ngp's `β₂ = 0.99, ε = 1e-15` for the hash grid). With the method's
/// `kernels = "fused"` each parameter's step is the one-pass op of
/// `kernels/adam.rs` ([`FusedAdam`]), lazy where the method asks (`model.ngp.lazy_adam`);
/// with `"tensor"`, Burn's `Adam` (never lazy: the method refuses the pair). Both keep
/// Burn's `AdamState`, so an optimiser checkpoint resumes under either.
pub fn optimizer(config: &RunConfig) -> ModuleOptimizer {
    let AdamSettings { beta_1, beta_2, epsilon, kernels, lazy } = SceneModelConfig::adam(config);
    match kernels {
        Kernels::Fused => ModuleOptimizer::from(FusedAdam { beta_1, beta_2, epsilon, lazy }),
        Kernels::Tensor => AdamConfig::new().with_beta_1(beta_1).with_beta_2(beta_2).with_epsilon(epsilon).init(),
    }
}

/// One optimiser step of `model` on the raw gradients `grads`: the parameters of each of
/// `groups` at the group's rate at `step` (times `lr_scale`, the divergence guard's), every
/// other parameter at `lr`. Without groups this is one `optim.step(lr, …)`, as before groups
/// existed. Adam's state is per parameter, so stepping the groups one after another is the
/// same as one step with per-parameter rates.
pub fn step_groups<M: Module>(
    optim: &mut ModuleOptimizer,
    model: M,
    mut grads: Gradients,
    groups: &[ParamGroup],
    lr: f64,
    step: usize,
    lr_scale: f64,
) -> M {
    if groups.is_empty() {
        let grads = GradientsParams::from_grads(grads, &model);
        return optim.step(lr, model, grads);
    }
    let grouped: Vec<(f64, GradientsParams)> = groups
        .iter()
        .map(|g| (g.schedule.lr_at(step) * lr_scale, GradientsParams::from_params(&mut grads, &model, &g.params)))
        .collect();
    let rest = GradientsParams::from_module(&mut grads, &model);
    let mut model = optim.step(lr, model, rest);
    for (group_lr, g) in grouped {
        model = optim.step(group_lr, model, g);
    }
    model
}

/// Adam (no weight decay, no AMSGrad) with each parameter's step fused into one pass
/// ([`adam_step`]); its state is Burn's [`AdamState`]. `lazy`: values whose gradient is
/// exactly 0 keep their value and moments ([`AdamStep::lazy`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FusedAdam {
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
    pub lazy: bool,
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
        let (beta_1, beta_2, epsilon, lazy) = (self.beta_1, self.beta_2, self.epsilon, self.lazy);
        let step = AdamStep { lr: lr as f32, beta_1, beta_2, epsilon, time: time + 1, lazy };
        let (tensor, moment_1, moment_2) = adam_step(tensor, grad, moment_1, moment_2, step);
        (tensor, Some(AdamState::new(AdaptiveMomentumState::new(step.time, moment_1, moment_2))))
    }

    fn to_device<const D: usize>(mut state: Self::State<D>, device: &Device) -> Self::State<D> {
        state.momentum = state.momentum.to_device(device);
        state
    }
}

#[cfg(test)]
mod tests {
    use burn::module::Module;
    use burn::nn::{Linear, LinearConfig};

    use super::*;
    use crate::models::GroupSchedule;

    #[derive(Module, Debug)]
    struct Two {
        a: Linear,
        b: Linear,
    }

    fn values<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().convert::<f32>().try_to_vec::<f32>().expect("f32")
    }

    /// Adam's first step from zero moments is `θ − lr·g/(|g| + ε)` per entry: a group at lr 0
    /// keeps its weights, one at 0.5 moves by (nearly) 0.5 where its gradient is not 0, the
    /// rest moves at the run's rate; without groups the step is Burn's single step.
    #[test]
    fn groups_step_at_their_own_rates_and_no_groups_is_one_plain_step() {
        let device = Device::flex().autodiff();
        let model = Two { a: LinearConfig::new(3, 2).init(&device), b: LinearConfig::new(2, 1).init(&device) };
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.3f32, -0.7, 1.1, 0.5, 0.2, -0.4], [2, 3]), &device);
        let loss = |m: &Two| m.b.forward(m.a.forward(x.clone())).powf_scalar(2.0).sum();
        let config = RunConfig::default();
        let lr = 0.01;
        let ids_a = vec![model.a.weight.id];
        let frozen = GroupSchedule { lr: 0.0, final_ratio: 1.0, decay_steps: 1, warmup_steps: 0 };
        let groups = vec![ParamGroup { name: "a.weight".into(), params: ids_a, schedule: frozen }];
        let before_a = values(model.a.weight.val());
        let before_b = values(model.b.weight.val());
        let grads = loss(&model).backward();
        let g_a = values(model.a.weight.val().grad(&grads).expect("grad"));
        let g_b = values(model.b.weight.val().grad(&grads).expect("grad"));
        let mut optim = optimizer(&config);
        let stepped = step_groups(&mut optim, model.clone(), loss(&model).backward(), &groups, lr, 0, 1.0);
        assert_eq!(values(stepped.a.weight.val()), before_a, "the lr-0 group does not move");
        let eps = 1e-5f64;
        for ((new, old), g) in values(stepped.b.weight.val()).iter().zip(&before_b).zip(&g_b) {
            let want = f64::from(*old) - lr * f64::from(*g) / (f64::from(g.abs()) + eps);
            assert!((f64::from(*new) - want).abs() < 1e-6, "{new} against {want}");
        }
        // A group at 0.5, halved by the guard's scale 0.5: Adam's first step at 0.25, which is
        // (nearly) 0.25 where the gradient is far above ε and less where it is not (the
        // weights are drawn at random: the closed form is the oracle, not the 0.25).
        let fast = GroupSchedule { lr: 0.5, final_ratio: 1.0, decay_steps: 1, warmup_steps: 0 };
        let groups = vec![ParamGroup { name: "a.weight".into(), params: vec![model.a.weight.id], schedule: fast }];
        let mut optim = optimizer(&config);
        let stepped = step_groups(&mut optim, model.clone(), loss(&model).backward(), &groups, lr, 0, 0.5);
        for ((new, old), g) in values(stepped.a.weight.val()).iter().zip(&before_a).zip(&g_a) {
            let want = f64::from(*old) - 0.25 * f64::from(*g) / (f64::from(g.abs()) + eps);
            assert!((f64::from(*new) - want).abs() < 1e-6, "{old} → {new}, not {want}");
        }
        // No groups: the same as Burn's one step over every parameter.
        let mut one = optimizer(&config);
        let plain = one.step(lr, model.clone(), GradientsParams::from_grads(loss(&model).backward(), &model));
        let mut two = optimizer(&config);
        let grouped = step_groups(&mut two, model.clone(), loss(&model).backward(), &[], lr, 0, 1.0);
        assert_eq!(values(plain.a.weight.val()), values(grouped.a.weight.val()));
        assert_eq!(values(plain.b.bias.expect("bias").val()), values(grouped.b.bias.expect("bias").val()));
    }

    #[test]
    fn a_group_schedule_decays_exponentially() {
        let s = GroupSchedule { lr: 1e-3, final_ratio: 0.1, decay_steps: 5000, warmup_steps: 0 };
        assert_eq!(s.lr_at(0), 1e-3);
        assert!((s.lr_at(5000) - 1e-4).abs() < 1e-12);
        assert!((s.lr_at(2500) - 1e-3 * 0.1f64.sqrt()).abs() < 1e-12);
    }
}
