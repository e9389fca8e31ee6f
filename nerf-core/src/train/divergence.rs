//! The divergence guard's test: are the loss and every gradient finite?

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use burn::tensor::Gradients;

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
    fn a_nan_or_an_infinity_in_any_gradient_is_caught() {
        assert!(finite_with(&[]));
        assert!(finite_with(&[1e30, -1e30]), "large finite values");
        assert!(!finite_with(&[f32::NAN]));
        assert!(!finite_with(&[f32::INFINITY]));
        assert!(!finite_with(&[f32::NEG_INFINITY]));
        assert!(!finite_with(&[f32::INFINITY, f32::NEG_INFINITY]));
    }
}
