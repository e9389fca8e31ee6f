//! How a scene model renders one batch: one struct instead of positional flags.

use crate::models::nerfw::appearance::Appearance;

/// Options of [`SceneModel::forward`](crate::models::SceneModel::forward). The trainer gets
/// them from the model's [`before_step`](crate::models::SceneModel::before_step) hook; renders
/// use [`ForwardOptions::render`].
#[derive(Debug, Clone)]
pub struct ForwardOptions {
    /// NGP: samples per batch; rays are rendered (in order) until the marcher has produced
    /// this many, the rest of the batch is dropped. 0 = every ray.
    pub sample_budget: usize,
    /// NGP: run the gradient-free density pass for early ray termination (when the model's
    /// `early_stop` threshold is above 0).
    pub early_stop: bool,
    /// NeRF-W: which latents the render uses (models without latents ignore it).
    pub appearance: Appearance,
    /// A training step of a model with pose corrections (`[train.pose]`): move each ray by
    /// its image's correction. Renders (held-out views among them) use the poses as given.
    pub train_poses: bool,
}

impl ForwardOptions {
    /// A whole-image render: every ray, early termination, the latents `appearance` picks.
    pub fn render(appearance: Appearance) -> Self {
        Self { sample_budget: 0, early_stop: true, appearance, train_poses: false }
    }
}

impl Default for ForwardOptions {
    /// [`ForwardOptions::render`] with the mean appearance.
    fn default() -> Self {
        Self::render(Appearance::Mean)
    }
}
