//! Trainers and what they share: the one training loop (`training_loop.rs`), step reports and
//! errors, schedules, the optimiser, the divergence guard, and the image, scene and stereo
//! trainers (each a `TrainTask` of the loop).

pub mod divergence;
pub mod image_trainer;
pub mod memory;
pub mod optimizer;
pub mod report;
pub mod scene_trainer;
pub mod schedule;
pub mod stereo_trainer;
pub mod training_loop;

pub use image_trainer::{ImageEvent, ImageFit, fit_image};
pub use memory::{MemoryEstimate, MemoryPart, available_memory, data_memory, human_bytes, training_memory};
pub use optimizer::optimizer;
pub use report::{FitError, StepReport, StopReason};
pub use scene_trainer::{SceneEvent, SceneFit, TrainState, fit_scene};
pub use stereo_trainer::{StereoFit, StereoView, fit_stereo, nearest_frames};
pub use training_loop::{
    LoopRun, LoopState, StepOutcome, StepState, TrainTask, clear_stop_request, request_stop, train_loop,
};
