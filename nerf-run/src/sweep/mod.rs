//! Seed and hyperparameter sweeps (`nerf-cli sweep`): where each method fails, and how often.
//!
//! | module | what |
//! |---|---|
//! | [`suite`] | the suite file and its expansion into a plan of tasks |
//! | [`outcome`] | judging a run: ok, collapsed, diverged, stalled (or an error) |
//! | [`execute`] | running tasks as fit processes, `--jobs` at a time, resumable |
//! | [`results`] | `results.jsonl`, `table.md`, and the per-config summaries the charts draw |
//! | [`slurm`] | the same plan as a Slurm array job |

pub mod execute;
pub mod outcome;
pub mod results;
pub mod slurm;
pub mod suite;
