//! The divergence guard every trainer (image, scene, stereo) runs after each backward pass:
//! are the loss and every gradient finite, and if not, what `train.divergence` says to do:
//! `"stop"` with [`FitError::Diverged`], or `"rollback"`: the training loop
//! (`train/training_loop.rs`) goes back to its last good state (its last checkpoint, or the
//! start) with the learning rate halved, at most [`MAX_ROLLBACKS`] times.

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use burn::tensor::Gradients;

use crate::config::DivergencePolicy;
use crate::train::report::FitError;

#[cfg(doc)]
use crate::models::scene_model::SceneModel;

/// Rollbacks (`train.divergence = "rollback"`) before a run stops.
pub const MAX_ROLLBACKS: usize = 3;

/// Sums every gradient, read once: finite when every gradient is, NaN or infinite when one is
/// not (or, for finite values, when the sum overflows: a divergence too).
struct GradientCheck<'a> {
    grads: &'a Gradients,
    total: Option<Tensor<1>>,
}

impl ModuleVisitor for GradientCheck<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = param.val().grad(self.grads) {
            // A NaN or an infinity anywhere makes the plain sum NaN or infinite (∞ − ∞ is NaN),
            // so no `abs` pass is needed: one reduction per parameter.
            let s = g.sum();
            self.total = Some(match self.total.take() {
                Some(t) => t + s,
                None => s,
            });
        }
    }
}

/// Whether every gradient of `model` (a [`SceneModel`] in training) in `grads` is finite (one
/// read-back).
pub fn gradients_finite<M: Module>(model: &M, grads: &Gradients) -> bool {
    let mut check = GradientCheck { grads, total: None };
    model.visit(&mut check);
    check.total.is_none_or(|t| t.into_scalar::<f32>().is_finite())
}

/// Why a step diverged: its loss is not finite, or (given the raw gradients) a gradient is not.
/// `None` for a healthy step.
pub fn divergence<M: Module>(loss: f64, model: &M, grads: Option<&Gradients>) -> Option<String> {
    if !loss.is_finite() {
        Some(format!("the loss is {loss}"))
    } else if grads.is_some_and(|g| !gradients_finite(model, g)) {
        Some("a gradient is not finite".to_owned())
    } else {
        None
    }
}

/// The guard's count of rollbacks and its decision, shared by the trainers.
#[derive(Debug, Clone)]
pub struct DivergenceGuard {
    policy: DivergencePolicy,
    /// Rollbacks so far in this call.
    pub rollbacks: usize,
}

impl DivergenceGuard {
    pub fn new(policy: DivergencePolicy) -> Self {
        Self { policy, rollbacks: 0 }
    }

    /// A step (`step`, 1-based, at learning rate `lr`) diverged for `reason`: under
    /// `"rollback"`, while fewer than [`MAX_ROLLBACKS`] were made, counts one and returns the
    /// learning-rate scale to go back with (half of the good state's `good_scale`); otherwise
    /// the error that stops the fit.
    pub fn roll_back(&mut self, reason: String, step: usize, lr: f64, good_scale: f64) -> Result<f64, FitError> {
        if self.policy == DivergencePolicy::Rollback && self.rollbacks < MAX_ROLLBACKS {
            self.rollbacks += 1;
            return Ok(good_scale * 0.5);
        }
        Err(FitError::Diverged { step, reason, lr })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::nn::LinearConfig;

    /// A linear layer's gradients from inputs holding `bad`: `∂L/∂W = xᵀ·1` carries it, the
    /// bias's gradient does not. `+∞` and `−∞` in one gradient sum to NaN: caught too.
    fn finite_with(bad: &[f32]) -> bool {
        let device = Device::flex().autodiff();
        let layer = LinearConfig::new(3, 2).init(&device);
        let mut x = vec![0.5f32; 3 * bad.len().max(1)];
        for (row, b) in bad.iter().enumerate() {
            x[row * 3 + 1] = *b;
        }
        let x = Tensor::<2>::from_data(TensorData::new(x, [bad.len().max(1), 3]), &device);
        let grads = layer.forward(x).sum().backward();
        gradients_finite(&layer, &grads)
    }

    #[test]
    fn the_guard_stops_or_rolls_back_as_the_policy_says_and_at_most_three_times() {
        let mut stop = DivergenceGuard::new(DivergencePolicy::Stop);
        let e = stop.roll_back("the loss is NaN".into(), 7, 0.5, 1.0).expect_err("stop");
        assert!(matches!(e, FitError::Diverged { step: 7, lr, .. } if lr == 0.5), "{e:?}");
        assert_eq!(stop.rollbacks, 0);
        let mut back = DivergenceGuard::new(DivergencePolicy::Rollback);
        assert_eq!(back.roll_back("x".into(), 3, 1.0, 1.0).ok(), Some(0.5));
        assert_eq!(back.roll_back("x".into(), 3, 1.0, 0.5).ok(), Some(0.25));
        assert_eq!(back.roll_back("x".into(), 3, 1.0, 0.25).ok(), Some(0.125));
        assert!(back.roll_back("x".into(), 3, 1.0, 0.125).is_err(), "a fourth divergence stops the fit");
        assert_eq!(back.rollbacks, MAX_ROLLBACKS);
    }

    #[test]
    fn a_divergence_names_a_non_finite_loss_before_the_gradients() {
        let device = Device::flex().autodiff();
        let layer = LinearConfig::new(3, 2).init(&device);
        assert_eq!(divergence(f64::NAN, &layer, None).as_deref(), Some("the loss is NaN"));
        assert_eq!(divergence(f64::INFINITY, &layer, None).as_deref(), Some("the loss is inf"));
        assert_eq!(divergence(1.0, &layer, None), None);
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.5, f32::NAN, 0.5], [1, 3]), &device);
        let grads = layer.forward(x).sum().backward();
        assert_eq!(divergence(1.0, &layer, Some(&grads)).as_deref(), Some("a gradient is not finite"));
    }

    #[test]
    fn a_nan_or_an_infinity_in_any_gradient_is_caught() {
        assert!(finite_with(&[]));
        assert!(finite_with(&[1e30, -1e30]), "large finite values");
        assert!(!finite_with(&[f32::NAN]));
        assert!(!finite_with(&[f32::INFINITY]));
        assert!(!finite_with(&[f32::NEG_INFINITY]));
        assert!(!finite_with(&[f32::INFINITY, f32::NEG_INFINITY]));
    }
}
