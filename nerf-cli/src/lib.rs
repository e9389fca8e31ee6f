//! The `nerf-cli` command line (see `../shared/cli-contract.md` and `nerf-cli --help`).
//! This crate is the only one that names a backend ([`backend`]).

pub mod backend;
mod bench_chart;
mod camera_plot;
mod checkpoint;
mod cli;
mod commands;
mod peak_memory;
mod progress;
mod run_dir;
mod scene_checkpoint;
mod summary;

pub use checkpoint::{CheckpointInfo, load_checkpoint_model, write_checkpoint};
pub use cli::{Cli, Command, FitArgs, main_with_args};
pub use commands::bench::{BenchPoint, Suite, SuiteRun, eval_times, load_suite};
pub use commands::fit::{FitOutcome, config_differences, run_fit};
pub use commands::stereo::{StereoReport, StereoViewReport};
pub use scene_checkpoint::{SceneCheckpointInfo, load_scene_checkpoint, load_scene_model, write_scene_checkpoint};
pub use run_dir::RunDir;
pub use summary::{NgpSummary, Summary};
