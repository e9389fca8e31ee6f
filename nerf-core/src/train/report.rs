//! What every trainer reports: a logged step, why training stopped, and how it failed.

use serde::{Deserialize, Serialize};

/// One logged training step.
#[derive(Debug, Clone, PartialEq)]
pub struct StepReport {
    /// 1-based count of completed steps.
    pub step: usize,
    pub total_steps: usize,
    /// Training seconds so far (validation excluded).
    pub elapsed_s: f64,
    /// MSE of this step's batch.
    pub loss: f64,
    /// PSNR of this step's batch (dB).
    pub psnr: f64,
    pub lr: f64,
    /// PSNR (dB) of the 8-bit render on the validation pixels (all pixels, or the held-out
    /// ones with `data.holdout = "grid"`), when validation ran at this step.
    pub val_psnr: Option<f64>,
    /// SSIM of the validation render(s), when validation ran and the images are ≥ 11×11.
    pub val_ssim: Option<f64>,
    /// Samples (pixels) per training second, averaged since the start.
    pub samples_per_s: f64,
    /// Scene fits: field evaluations (with gradients) per training ray over the steps since
    /// the previous report.
    pub samples_per_ray: Option<f64>,
}

/// Why training stopped (`stopped_by` in `summary.json`: `"steps"` or `"max_seconds"`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum StopReason {
    /// `train.steps` were done.
    Steps,
    /// `train.max_seconds` of training time passed.
    MaxSeconds,
}

nerf_data::display_as_config_name!(StopReason);

/// Failures of a fit.
#[derive(Debug, thiserror::Error)]
pub enum FitError {
    #[error(
        "training diverged at step {step}: {reason}. Likely causes: a learning rate too high for this \
         model (lr = {lr:e} at this step), or an input with NaN values"
    )]
    Diverged { step: usize, reason: String, lr: f64 },
    #[error("the image has no pixels to train or to validate on")]
    EmptyImage,
    /// The observer asked the trainer to stop (a checkpoint could not be written, say).
    #[error("training was stopped at step {step}")]
    Stopped { step: usize },
    /// [`request_stop`](crate::train::training_loop::request_stop) (Ctrl-C) stopped the fit
    /// after step `step`, whose checkpoint was written.
    #[error(
        "interrupted after step {step}, whose checkpoint is written: continue with `nerf-cli fit --resume RUN_DIR`"
    )]
    Interrupted { step: usize },
    /// A resumed model does not fit the scene it is trained on.
    #[error("{0}")]
    SceneMismatch(String),
    /// Steps in a row whose rays took no sample, so that nothing could learn (an ngp marching
    /// step longer than the scene box, or an occupancy grid with no occupied cell).
    #[error(
        "{steps} training steps in a row up to step {step} took no samples along their rays: nothing can \
         learn. Check model.ngp.step against the scene box and model.ngp.grid_threshold"
    )]
    NoSamples { step: usize, steps: usize },
}
