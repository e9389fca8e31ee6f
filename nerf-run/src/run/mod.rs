//! What a run directory holds and the helpers every command shares to write and read it:
//! the directory itself, `metrics.jsonl` lines, `summary.json`, the image target, and the
//! image and scene checkpoints.

pub mod checksum;
pub mod image_checkpoint;
pub mod image_target;
pub mod legacy_checkpoint;
pub mod lock;
pub mod metrics_line;
pub mod open;
pub mod pose_report;
pub mod resume;
pub mod run_dir;
pub mod scene_checkpoint;
pub mod scene_data;
pub mod slug;
pub mod summary;
