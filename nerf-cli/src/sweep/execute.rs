//! Running a plan's tasks: each task is one `nerf-cli fit` process on its own run directory
//! (`runs/<id>/`, output in `logs/<id>.log`), judged when it ends and recorded in
//! `runs/<id>/outcome.json`. A task whose `outcome.json` exists with the plan's fingerprint
//! is finished and skipped; any other run directory (a killed run, a stale config, an error)
//! is cleared and run again, so a killed sweep re-run with the same folder picks up where it
//! stopped.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use serde::{Deserialize, Serialize};

use crate::run::summary::Summary;
use crate::sweep::outcome::{Evidence, Outcome, classify};
use crate::sweep::suite::{Plan, Task};

/// `runs/<id>/outcome.json`: a finished task's verdict and figures.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
pub struct TaskRecord {
    pub fingerprint: String,
    pub outcome: Outcome,
    pub detail: String,
    pub final_psnr: Option<f64>,
    pub baseline_psnr: Option<f64>,
    pub second_half_gain: Option<f64>,
    pub rollbacks: usize,
    pub steps: usize,
    pub train_seconds: f64,
    /// Seconds the fit process ran (loading and validation included).
    pub wall_seconds: f64,
}

/// The run directory of `task` in the sweep folder `out`.
pub fn run_dir(out: &Path, task: &Task) -> PathBuf {
    out.join("runs").join(&task.id)
}

/// The validation curve in a run directory's `metrics.jsonl`: `(training s, val PSNR)`.
pub fn read_curve(dir: &Path) -> Vec<(f64, f64)> {
    let Ok(text) = std::fs::read_to_string(dir.join("metrics.jsonl")) else { return Vec::new() };
    text.lines()
        .filter_map(|l| serde_json::from_str::<serde_json::Value>(l).ok())
        .filter_map(|v| Some((v["elapsed_s"].as_f64()?, v["val_psnr"].as_f64()?)))
        .collect()
}

/// `task`'s record if it has one for the plan's config (an `error` included).
pub fn read_record(out: &Path, task: &Task) -> Option<TaskRecord> {
    let text = std::fs::read_to_string(run_dir(out, task).join("outcome.json")).ok()?;
    let record: TaskRecord = serde_json::from_str(&text).ok()?;
    (record.fingerprint == task.fingerprint).then_some(record)
}

/// `task`'s record if it finished with the plan's config (an `error` does not count).
pub fn finished_record(out: &Path, task: &Task) -> Option<TaskRecord> {
    read_record(out, task).filter(|r| r.outcome != Outcome::Error)
}

/// What a fit left in `dir` (its `summary` already read, and its log), for [`classify`].
fn evidence(dir: &Path, summary: Option<&Summary>, log: &Path, finished: bool) -> Evidence {
    let divergence = std::fs::read_to_string(dir.join("divergence.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .map(|v| format!("{} at step {}", v["reason"].as_str().unwrap_or("?"), v["step"]));
    let error = std::fs::read_to_string(log).ok().and_then(|t| {
        t.lines()
            .rev()
            .find(|l| l.starts_with("error:"))
            .or(t.lines().rev().find(|l| !l.trim().is_empty()))
            .map(str::to_owned)
    });
    Evidence {
        finished: finished && summary.is_some(),
        divergence,
        error,
        curve: read_curve(dir),
        final_psnr: summary.map(|s| s.final_psnr),
        baseline_psnr: summary.and_then(|s| s.baseline_psnr),
        rollbacks: summary.map_or(0, |s| s.rollbacks),
    }
}

/// Runs one task with the nerf-cli executable `exe` (unless it finished already); returns its
/// record and whether it ran now.
pub fn run_task(plan: &Plan, task: &Task, out: &Path, exe: &Path) -> Result<(TaskRecord, bool)> {
    if let Some(record) = finished_record(out, task) {
        return Ok((record, false));
    }
    let dir = run_dir(out, task);
    if dir.exists() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("cannot clear the unfinished run {}", dir.display()))?;
    }
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let log_path = logs.join(format!("{}.log", task.id));
    let log = std::fs::File::create(&log_path).with_context(|| format!("cannot create {}", log_path.display()))?;
    let mut cmd = std::process::Command::new(exe);
    cmd.arg("fit").arg("--config").arg(&task.config).arg("--out").arg(&dir).arg("--quiet");
    for s in &task.sets {
        cmd.arg("--set").arg(s);
    }
    cmd.stdout(log.try_clone()?).stderr(log).stdin(std::process::Stdio::null());
    let started = Instant::now();
    let status = cmd.status().with_context(|| format!("cannot start {}", exe.display()))?;
    let wall_seconds = started.elapsed().as_secs_f64();
    let summary: Option<Summary> =
        std::fs::read_to_string(dir.join("summary.json")).ok().and_then(|t| serde_json::from_str(&t).ok());
    let e = evidence(&dir, summary.as_ref(), &log_path, status.success());
    let verdict = classify(&e, &plan.thresholds);
    let record = TaskRecord {
        fingerprint: task.fingerprint.clone(),
        outcome: verdict.outcome,
        detail: verdict.detail,
        final_psnr: e.final_psnr.or(e.curve.last().map(|p| p.1)),
        baseline_psnr: e.baseline_psnr,
        second_half_gain: verdict.second_half_gain,
        rollbacks: e.rollbacks,
        steps: summary.as_ref().map_or(0, |s| s.steps),
        train_seconds: summary.as_ref().map_or(0.0, |s| s.train_seconds),
        wall_seconds,
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    nerf_data::atomic_write(&dir.join("outcome.json"), serde_json::to_string_pretty(&record)?.as_bytes())?;
    Ok((record, true))
}

/// Runs every unfinished task of `plan`, `jobs` at a time; prints one line per task.
pub fn run_plan(plan: &Plan, out: &Path, jobs: usize) -> Result<()> {
    let exe = std::env::current_exe().context("cannot find the nerf-cli executable")?;
    let total = plan.tasks.len();
    let queue = Mutex::new(plan.tasks.iter().collect::<VecDeque<_>>());
    let done = Mutex::new(0usize);
    let failure: Mutex<Option<anyhow::Error>> = Mutex::new(None);
    std::thread::scope(|scope| {
        for _ in 0..jobs.clamp(1, total.max(1)) {
            scope.spawn(|| {
                // The guard is dropped inside `map`: the queue is not held while the task runs.
                while let Some(task) = queue.lock().map(|mut q| q.pop_front()).ok().flatten() {
                    let result = run_task(plan, task, out, &exe);
                    let mut n = done.lock().unwrap_or_else(|p| p.into_inner());
                    *n += 1;
                    match result {
                        Ok((r, ran)) => eprintln!(
                            "sweep {}: [{}/{total}] {}: {}{} ({})",
                            plan.name,
                            *n,
                            task.id,
                            r.outcome,
                            if ran { format!(" in {:.0} s", r.wall_seconds) } else { ", finished earlier".into() },
                            r.detail
                        ),
                        Err(e) => {
                            failure.lock().unwrap_or_else(|p| p.into_inner()).get_or_insert(e);
                            queue.lock().unwrap_or_else(|p| p.into_inner()).clear();
                        }
                    }
                }
            });
        }
    });
    match failure.into_inner().map_err(|_| anyhow!("a sweep worker panicked"))? {
        Some(e) => Err(e),
        None => Ok(()),
    }
}
