//! What a scene model returns for a batch, and the loss it is trained on.

use burn::prelude::*;

use crate::models::nerfw::transient_render::TransientRender;
use crate::render::losses::{mse, nerfw_loss};
use crate::render::volume::RenderOutput;

/// Typed output of [`SceneModel::forward`](crate::models::SceneModel::forward).
#[derive(Debug, Clone)]
pub struct SceneOutput {
    /// The final render (NeRF: the fine pass if there is one).
    pub render: RenderOutput,
    /// NeRF's coarse pass when a fine pass exists (it is part of the loss).
    pub coarse: Option<RenderOutput>,
    /// Rays rendered: the first `rays` of the batch.
    pub rays: usize,
    /// Field evaluations with gradients.
    pub samples: usize,
    /// Samples before early ray termination (NGP; equal to `samples` for NeRF).
    pub marched: usize,
    /// NeRF-W's transient parts (training renders of a model with a transient head).
    pub transient: Option<TransientRender>,
    /// A weighted regulariser added to the loss (the MPI's total variation).
    pub regulariser: Option<Tensor<1>>,
}

impl SceneOutput {
    /// The loss against `target` `[rays, 3]`: the MSE of the render (plus the coarse pass's);
    /// with a transient field NeRF-W's loss ([`nerfw_loss`]); plus the regulariser, if any.
    pub fn loss(&self, target: Tensor<2>) -> Tensor<1> {
        let data = match (&self.transient, &self.coarse) {
            (Some(t), _) => {
                nerfw_loss(self.render.rgb.clone(), target, t.beta.clone(), t.sigma.clone(), t.density_weight)
            }
            (None, Some(c)) => mse(self.render.rgb.clone(), target.clone()) + mse(c.rgb.clone(), target),
            (None, None) => mse(self.render.rgb.clone(), target),
        };
        match &self.regulariser {
            Some(r) => data + r.clone(),
            None => data,
        }
    }
}
