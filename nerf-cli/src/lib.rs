//! The `nerf-cli` command line (its surface is `docs/cli.md` and `nerf-cli --help`): a thin
//! layer of argument parsing over the run library (`nerf-run`) and nerf-core. This crate is
//! the only one that names a backend ([`backend`]).
//!
//! | module | what |
//! |---|---|
//! | [`cli`] | argument parsing and the one-line error report |
//! | `commands` | one file per subcommand; commands do not call each other |
//! | `args` | argument value types shared by several commands |
//! | `progress`, [`malloc_tuning`] | the progress bar, the allocator's settings |
//!
//! [`run`], [`sweep`] and [`view`] are nerf-run's modules, re-exported under their old paths.

mod args;
pub mod backend;
pub mod cli;
mod commands;
mod interrupt;
pub mod malloc_tuning;
mod progress;

pub use cli::{Cli, Command, FitArgs, main_with_args};
pub use commands::fit::{FitOutcome, MemoryLimit, run_fit};
pub use commands::stereo::{StereoReport, StereoViewReport};
pub use nerf_run::bench::{BenchPoint, Suite, SuiteRun, eval_times, load_suite};
pub use nerf_run::run::resume::config_differences;
pub use nerf_run::{charts, run, suite, sweep, view};
