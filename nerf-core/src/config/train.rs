//! `[train]`: the optimiser, its schedule, batches, checkpoints and the divergence guard.

use serde::{Deserialize, Serialize};

/// `[train]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainSection {
    /// Optimizer steps.
    pub steps: usize,
    /// Adam learning rate at step 0.
    pub lr: f64,
    /// Learning rate after `lr_decay_steps` steps divided by `lr`: `lr·ratio^(step/decay_steps)`
    /// (exponential decay as in NeRF; 1 = constant).
    pub lr_final_ratio: f64,
    /// Steps over which the learning rate falls by `lr_final_ratio`; 0 = `steps − 1` (the last
    /// step then runs at `lr·ratio`). Set it to keep the schedule when a resumed run extends
    /// `steps`.
    pub lr_decay_steps: usize,
    /// Scene fits: seconds of training (validation excluded, summed over resumes) over which
    /// the learning rate falls by `lr_final_ratio`, in place of `lr_decay_steps`:
    /// `lr·ratio^(seconds/lr_decay_seconds)`; 0 = by steps. A time-budgeted run then ends its
    /// schedule with its budget on a machine of any speed; the rate depends on the clock, so
    /// such a run is not reproducible step for step.
    pub lr_decay_seconds: f64,
    /// Samples (pixels or rays) per step; 0 = all pixels of the image.
    pub batch_size: usize,
    /// Wall-clock budget in seconds; 0 = none. Training stops when it is reached and still
    /// writes its final checkpoint and summary.
    pub max_seconds: f64,
    /// Log a metrics line every this many steps.
    pub log_every: usize,
    /// Write a checkpoint every this many steps (0 = only at the end).
    pub checkpoint_every: usize,
    /// Scenes: draw rays from the central `precrop_fraction` of each image for the first
    /// `precrop_steps` steps (the known fix for NeRF collapsing to the background on lego).
    pub precrop_steps: usize,
    pub precrop_fraction: f32,
    /// Non-finite loss or gradients: `"stop"` or `"rollback"`.
    pub divergence: DivergencePolicy,
    /// `[train.pose]`: refine the training cameras' poses while fitting.
    pub pose: PoseSection,
}

/// `[train.pose]`: per-training-image pose corrections (rotation and translation, nerfacto's
/// SO3×R3 camera optimiser: `models/camera_opt`), a parameter group of their own with
/// `lr · lr_final_ratio^(step / lr_decay_steps)`. Off by default; the ngp method with the hash
/// grid, bounded or not, on world-space rays (not NDC).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseSection {
    pub enabled: bool,
    /// Adam learning rate of the corrections at step 0 (radians and scene units per step).
    pub lr: f64,
    pub lr_final_ratio: f64,
    pub lr_decay_steps: usize,
    /// The corrections' rate rises linearly from 0 over these first steps: while the field is
    /// still a blur its pose gradient is noise, which moves correct poses away.
    pub warmup_steps: usize,
}

impl Default for PoseSection {
    /// nerfacto's decay (÷10 over 5 000 steps) from a third of its rate (3e-4, not 1e-3), after
    /// a 200-step warm-up: on lego_100 (600 steps) the pair cost true poses 0.06 dB where
    /// nerfacto's 1e-3 without warm-up cost 1.5, and recovered more of what perturbed poses
    /// lost (79 % against 70 %; docs/results/pose.md).
    fn default() -> Self {
        Self { enabled: false, lr: 3e-4, lr_final_ratio: 0.1, lr_decay_steps: 5000, warmup_steps: 200 }
    }
}

impl Default for TrainSection {
    fn default() -> Self {
        Self {
            steps: 1000,
            lr: 5e-3,
            lr_final_ratio: 1.0,
            batch_size: 0,
            max_seconds: 0.0,
            log_every: 25,
            checkpoint_every: 0,
            lr_decay_steps: 0,
            lr_decay_seconds: 0.0,
            precrop_steps: 0,
            precrop_fraction: 0.5,
            divergence: DivergencePolicy::Stop,
            pose: PoseSection::default(),
        }
    }
}

/// What the trainer does when the loss or a gradient is not finite.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum DivergencePolicy {
    /// Stop with an error naming the step; the last good checkpoint is kept.
    #[default]
    Stop,
    /// Return to the last good state (the last checkpoint, or the start), halve the learning
    /// rate and go on; stop after 3 rollbacks.
    Rollback,
}
