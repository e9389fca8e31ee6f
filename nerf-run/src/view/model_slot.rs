//! The weights the viewer renders.
//!
//! `nerf-cli view` fills the slot from the run's checkpoint (and again when the checkpoint
//! changes: a run trained by another process is followed). `nerf-cli fit --view` fills it from
//! the trainer: a render request marks the slot as wanting fresher weights, and after its next
//! optimizer step the trainer stores `model.valid()` there, a copy that shares the tensors (no
//! data is copied) and has no autodiff graph. Rendering then runs on the viewer's threads from
//! that snapshot, while training goes on; nothing of the trainer's state (weights, Adam's
//! moments, its random stream) is lent to the viewer, so a fit with a viewer attached trains
//! bit for bit as one without (tested).

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex, MutexGuard};

use burn::module::Module;
use nerf_core::models::SceneModel;

/// Weights at a training step.
pub struct Snapshot {
    /// Optimizer steps done when the weights were taken.
    pub step: usize,
    pub model: SceneModel,
}

impl std::fmt::Debug for Snapshot {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Snapshot").field("step", &self.step).finish_non_exhaustive()
    }
}

/// The latest snapshot, shared between the trainer (or loader) and the viewer's threads.
#[derive(Debug, Default)]
pub struct ModelSlot {
    latest: Mutex<Option<Arc<Snapshot>>>,
    wanted: AtomicBool,
    /// The trainer's latest step, whether or not a snapshot was taken there.
    step: std::sync::atomic::AtomicUsize,
}

impl ModelSlot {
    fn lock(&self) -> MutexGuard<'_, Option<Arc<Snapshot>>> {
        self.latest.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
    }

    /// Stores `model` (already without gradients) as the weights after `step` steps.
    pub fn set(&self, step: usize, model: SceneModel) {
        self.step.store(step, Ordering::Release);
        *self.lock() = Some(Arc::new(Snapshot { step, model }));
    }

    /// The trainer's call after each step: keeps a snapshot if a render asked for one since
    /// the last (otherwise it costs an atomic load).
    pub fn offer(&self, step: usize, model: &SceneModel) {
        self.step.store(step, Ordering::Release);
        if self.wanted.swap(false, Ordering::AcqRel) || self.lock().is_none() {
            *self.lock() = Some(Arc::new(Snapshot { step, model: model.valid() }));
        }
    }

    /// Asks the trainer for the weights of its next step.
    pub fn want_fresh(&self) {
        self.wanted.store(true, Ordering::Release);
    }

    /// The latest snapshot, if there is one yet.
    pub fn latest(&self) -> Option<Arc<Snapshot>> {
        self.lock().clone()
    }

    /// The latest step the trainer reported (or the loaded checkpoint's).
    pub fn step(&self) -> usize {
        self.step.load(Ordering::Acquire)
    }
}
