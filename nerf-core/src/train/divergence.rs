//! The divergence guard's test: are the loss and every gradient finite?

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use burn::tensor::Gradients;

use crate::models::scene_model::SceneModel;

/// Rollbacks (`train.divergence = "rollback"`) before a run stops.
pub const MAX_ROLLBACKS: usize = 3;

/// Sums |g| over every gradient, read once: finite iff every gradient is.
struct GradientCheck<'a> {
    grads: &'a Gradients,
    total: Option<Tensor<1>>,
}

impl ModuleVisitor for GradientCheck<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = param.val().grad(self.grads) {
            let s = g.abs().sum();
            self.total = Some(match self.total.take() {
                Some(t) => t + s,
                None => s,
            });
        }
    }
}

/// Whether every gradient of `model` in `grads` is finite (one read-back).
pub fn gradients_finite(model: &SceneModel, grads: &Gradients) -> bool {
    let mut check = GradientCheck { grads, total: None };
    model.visit(&mut check);
    check.total.is_none_or(|t| t.into_scalar::<f32>().is_finite())
}
