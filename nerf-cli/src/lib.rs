//! The `nerf-cli` command line (its surface is `docs/cli.md` and `nerf-cli --help`). This
//! crate is the only one that names a backend ([`backend`]).
//!
//! | module | what |
//! |---|---|
//! | [`cli`] | argument parsing and the one-line error report |
//! | `commands` | one file per subcommand; commands do not call each other |
//! | [`run`] | the run directory and what every command reads and writes in it |
//! | [`sweep`] | seed and grid sweeps: plans, outcomes, results, Slurm |
//! | [`view`] | the browser viewer: its server, page, camera requests and camera paths |
//! | `args` | argument value types shared by several commands |
//! | `charts`, `progress`, `peak_memory` | pictures, the progress bar, peak memory |

mod args;
pub mod backend;
mod charts;
pub mod cli;
mod commands;
pub mod malloc_tuning;
mod peak_memory;
mod progress;
pub mod run;
pub mod sweep;
pub mod view;

pub use cli::{Cli, Command, FitArgs, main_with_args};
pub use commands::bench::{BenchPoint, Suite, SuiteRun, eval_times, load_suite};
pub use commands::fit::{FitOutcome, MemoryLimit, config_differences, run_fit};
pub use commands::stereo::{StereoReport, StereoViewReport};
