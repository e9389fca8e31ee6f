//! The run library: everything a command reads and writes around a fit, so that `nerf-cli` is a
//! thin layer of argument parsing over it. Like nerf-core it names no backend: functions take
//! the runtime `Device` that nerf-cli picks.
//!
//! | module | what |
//! |---|---|
//! | [`run`] | the run directory, checkpoints, the resume policy, the typed metrics line, the summary |
//! | [`suite`] | the suite file bench and sweep read (one type; each refuses the other's keys) |
//! | [`bench`] | bench suites: the bench's checks, its validation times, the points a bench writes |
//! | [`sweep`] | seed and grid sweeps: plans, outcomes, results, Slurm scripts |
//! | [`charts`] | the bench's and the sweep's charts, inspect's camera plot, axis ticks |
//! | [`view`] | the browser viewer: its server, page, camera requests and camera paths |
//! | [`peak_memory`] | the process's peak resident memory |
//! | [`process`] | `nerf-cli process`: photos or a video posed by COLMAP into a capture |

pub mod bench;
pub mod charts;
pub mod peak_memory;
pub mod process;
pub mod run;
pub mod suite;
pub mod sweep;
pub mod view;
