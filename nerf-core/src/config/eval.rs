//! `[eval]`: validation during training and how `nerf-cli eval` scores.

use serde::{Deserialize, Serialize};

/// `[eval]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalSection {
    /// Validate every this many steps (0 = only at the end).
    pub every: usize,
    /// Scenes: validation images rendered at each validation (evenly spaced through the val
    /// split; 0 = all). `nerf-cli eval` always renders the whole split.
    pub val_images: usize,
    /// Rays per forward pass when rendering whole images (bounds memory; instant-ngp also caps
    /// the samples per pass: `NgpModel::render_sample_budget`).
    pub chunk: usize,
    /// Also validate once training time (seconds, validation excluded) passes each of these
    /// (ascending): the bench's log-spaced evaluation points.
    pub at_seconds: Vec<f64>,
    /// Which appearance latent scores a held-out image (models with `[model.nerfw]`
    /// appearance): `"mean"` or `"left-half"` (NeRF-W's protocol).
    pub appearance: EvalAppearance,
    /// `"left-half"`: Adam steps and learning rate of the latent fit, rays per step.
    pub appearance_steps: usize,
    pub appearance_lr: f64,
    pub appearance_rays: usize,
}

/// `[eval] appearance`
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "kebab-case")]
pub enum EvalAppearance {
    /// The mean of the training images' latents; every pixel is scored.
    #[default]
    Mean,
    /// A latent fitted (model frozen) on the left half of each image, which is then scored on
    /// its right half only; models without latents are scored on the right half too.
    LeftHalf,
}

nerf_data::display_as_config_name!(EvalAppearance);

impl Default for EvalSection {
    fn default() -> Self {
        Self {
            every: 250,
            val_images: 2,
            chunk: 4096,
            at_seconds: Vec::new(),
            appearance: EvalAppearance::Mean,
            appearance_steps: 64,
            appearance_lr: 0.05,
            appearance_rays: 1024,
        }
    }
}
