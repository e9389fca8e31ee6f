//! The `nerf-cli` command line (see `../shared/cli-contract.md` and `nerf-cli --help`).
//! This crate is the only one that names a backend ([`backend`]).

pub mod backend;
mod camera_plot;
mod checkpoint;
mod cli;
mod commands;
mod progress;
mod run_dir;
mod summary;

pub use checkpoint::{CheckpointInfo, load_checkpoint_model, write_checkpoint};
pub use cli::{Cli, Command, FitArgs, main_with_args};
pub use commands::fit::{FitOutcome, run_fit};
pub use run_dir::RunDir;
pub use summary::Summary;
