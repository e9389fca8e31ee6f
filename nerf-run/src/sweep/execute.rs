//! Running a plan's tasks: each task is one `nerf-cli fit` process on its own run directory
//! (`runs/<id>/`, output in `logs/<id>.log`), judged when it ends and recorded in
//! `runs/<id>/outcome.json`. A task whose `outcome.json` exists with the plan's fingerprint
//! is finished and skipped. A killed scene run of the same plan (its `logs/<id>.fingerprint`
//! is the task's and it wrote a checkpoint) is resumed from that checkpoint (`fit --resume`);
//! any other run directory (a stale config, an error, an image fit, a run killed before its
//! first checkpoint) is cleared and run again. So a killed sweep re-run with the same folder,
//! or a Slurm task requeued mid-run, redoes neither finished tasks nor a task's checkpointed
//! steps. A finished run is judged again from its files whenever results are gathered
//! ([`rejudge`]), so changed thresholds apply without training anything again.

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use anyhow::{Context, Result, anyhow};
use serde::{Deserialize, Serialize};

use crate::run::metrics_line::read_metrics;
use crate::run::summary::Summary;
use crate::sweep::outcome::{Evidence, Outcome, classify};
use crate::sweep::suite::{Budget, Plan, Task};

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
    /// Seconds the fit process ran (loading and validation included); a resumed task's last
    /// attempt only.
    pub wall_seconds: f64,
    /// The checkpoint step a killed attempt of this task was resumed from (absent: it ran
    /// from step 0).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resumed_from: Option<usize>,
}

/// The run directory of `task` in the sweep folder `out`.
pub fn run_dir(out: &Path, task: &Task) -> PathBuf {
    out.join("runs").join(&task.id)
}

/// `task`'s output in the sweep folder `out`: `logs/<id>.log`.
pub fn log_path(out: &Path, task: &Task) -> PathBuf {
    out.join("logs").join(format!("{}.log", task.id))
}

/// The environment variable naming the file a failing nerf-cli writes its error to (one line,
/// the one it prints as `error: …`): a sweep reads a task's failure from the process itself,
/// not from the last line of its log that happens to start with `error:` (a graphics driver
/// prints such lines too).
pub const ERROR_FILE_ENV: &str = "NERF_ERROR_FILE";

/// `logs/<id>.fingerprint`: the fingerprint of the task whose fit writes `runs/<id>/`, written
/// before it starts (a resume needs the run to be of the plan's config, not a stale one's).
fn fingerprint_path(out: &Path, task: &Task) -> PathBuf {
    out.join("logs").join(format!("{}.fingerprint", task.id))
}

/// The checkpoint step `dir` can resume `task` from: an unfinished scene run (no
/// `summary.json`) of this task's fingerprint that wrote a checkpoint.
fn resumable_step(out: &Path, task: &Task, dir: &Path) -> Option<usize> {
    let stamp = std::fs::read_to_string(fingerprint_path(out, task)).ok()?;
    if stamp.trim() != task.fingerprint || dir.join("summary.json").exists() {
        return None;
    }
    let info = crate::run::scene_checkpoint::read_info(dir).ok()?;
    // Only scene fits resume (an image fit's checkpoint is not one to continue).
    let config = nerf_core::config::load_config_str(&info.config, "the checkpoint's config", &[]).ok()?;
    config.config.model.kind.is_scene().then_some(info.step)
}

/// Where a task's fit writes its error ([`ERROR_FILE_ENV`]).
fn error_path(out: &Path, task: &Task) -> PathBuf {
    out.join("logs").join(format!("{}.error", task.id))
}

fn read_summary(dir: &Path) -> Option<Summary> {
    std::fs::read_to_string(dir.join("summary.json")).ok().and_then(|t| serde_json::from_str(&t).ok())
}

/// The validations in a run directory's `metrics.jsonl`: `(step, training s, val PSNR)`.
pub fn read_validations(dir: &Path) -> Vec<(f64, f64, f64)> {
    read_metrics(dir)
        .into_iter()
        .filter(|m| !m.elapsed_s.is_nan())
        .filter_map(|m| Some((m.step as f64, m.elapsed_s, m.val_psnr?)))
        .collect()
}

/// The validation curve the charts draw: `(training s, val PSNR)`.
pub fn time_curve(validations: &[(f64, f64, f64)]) -> Vec<(f64, f64)> {
    validations.iter().map(|&(_, t, p)| (t, p)).collect()
}

/// The curve a verdict reads: `(step, val PSNR)` under a step budget, `(training s, val PSNR)`
/// under a time budget.
fn progress_curve(validations: &[(f64, f64, f64)], budget: &Budget) -> Vec<(f64, f64)> {
    let by_step = matches!(budget, Budget::Steps(_));
    validations.iter().map(|&(s, t, p)| (if by_step { s } else { t }, p)).collect()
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

/// What a fit left in `dir` (its `summary` and validations already read, and the reason it
/// gave for failing, if it failed), for [`classify`].
fn evidence(
    dir: &Path,
    summary: Option<&Summary>,
    validations: &[(f64, f64, f64)],
    reason: Option<String>,
    finished: bool,
    budget: &Budget,
) -> Evidence {
    let finished = finished && summary.is_some();
    let divergence = std::fs::read_to_string(dir.join("divergence.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
        .map(|v| format!("{} at step {}", v["reason"].as_str().unwrap_or("?"), v["step"]));
    let error = (!finished).then(|| reason.unwrap_or_else(|| "the fit wrote no summary.json".to_owned()));
    Evidence {
        finished,
        divergence,
        error,
        curve: progress_curve(validations, budget),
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
    let resumed_from = resumable_step(out, task, &dir);
    if dir.exists() && resumed_from.is_none() {
        std::fs::remove_dir_all(&dir).with_context(|| format!("cannot clear the unfinished run {}", dir.display()))?;
    }
    let logs = out.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let stamp = fingerprint_path(out, task);
    nerf_data::atomic_write(&stamp, task.fingerprint.as_bytes())?;
    let log_path = log_path(out, task);
    // A resumed attempt appends to the killed one's log.
    let log = std::fs::OpenOptions::new()
        .create(true)
        .write(true)
        .append(resumed_from.is_some())
        .truncate(resumed_from.is_none())
        .open(&log_path)
        .with_context(|| format!("cannot create {}", log_path.display()))?;
    let mut cmd = std::process::Command::new(exe);
    match resumed_from {
        Some(_) => cmd.arg("fit").arg("--resume").arg(&dir).arg("--quiet"),
        None => {
            cmd.arg("fit").arg("--config").arg(&task.config).arg("--out").arg(&dir).arg("--quiet");
            for s in &task.sets {
                cmd.arg("--set").arg(s);
            }
            &mut cmd
        }
    };
    let error_file = error_path(out, task);
    let _ = std::fs::remove_file(&error_file);
    cmd.env(ERROR_FILE_ENV, &error_file);
    cmd.stdout(log.try_clone()?).stderr(log).stdin(std::process::Stdio::null());
    let started = Instant::now();
    let status = cmd.status().with_context(|| format!("cannot start {}", exe.display()))?;
    let wall_seconds = started.elapsed().as_secs_f64();
    let summary = read_summary(&dir);
    // The process's own reason; without one it was killed (a signal, the OOM killer).
    let reason = match std::fs::read_to_string(&error_file) {
        Ok(text) => Some(format!("error: {}", text.trim())),
        Err(_) if !status.success() => {
            Some(format!("the fit ended ({status}) without giving a reason: killed, or out of memory?"))
        }
        Err(_) => None,
    };
    // A resume the fit refused (a moved data folder, a damaged checkpoint) is not tried again:
    // without the stamp the next attempt starts over.
    if resumed_from.is_some() && error_file.exists() {
        let _ = std::fs::remove_file(&stamp);
    }
    let e = evidence(&dir, summary.as_ref(), &read_validations(&dir), reason, status.success(), &task.budget);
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
        resumed_from,
    };
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    nerf_data::atomic_write(&dir.join("outcome.json"), serde_json::to_string_pretty(&record)?.as_bytes())?;
    Ok((record, true))
}

/// `record` (a finished run of `task`) judged again from the run's files (its `validations`
/// already read) with `plan`'s thresholds; `outcome.json` is rewritten when the verdict
/// changed. An `error`, or a run whose summary is gone, is returned as it was.
pub fn rejudge(
    plan: &Plan,
    out: &Path,
    task: &Task,
    record: TaskRecord,
    validations: &[(f64, f64, f64)],
) -> TaskRecord {
    let dir = run_dir(out, task);
    let summary = read_summary(&dir);
    if record.outcome == Outcome::Error || summary.is_none() {
        return record;
    }
    let e = evidence(&dir, summary.as_ref(), validations, None, true, &task.budget);
    let verdict = classify(&e, &plan.thresholds);
    if (verdict.outcome, &verdict.detail) == (record.outcome, &record.detail) {
        return record;
    }
    let record = TaskRecord {
        outcome: verdict.outcome,
        detail: verdict.detail,
        second_half_gain: verdict.second_half_gain,
        ..record
    };
    if let Ok(text) = serde_json::to_string_pretty(&record) {
        // The record in memory is right either way; a read-only folder keeps its old file.
        let _ = nerf_data::atomic_write(&dir.join("outcome.json"), text.as_bytes());
    }
    record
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sweep::outcome::Thresholds;

    /// A run slowed by load between its second and third validations: by the clock, the
    /// validation nearest half its training time is step 300 (45 s of 60) and the run looks
    /// stalled (+0.3 dB); by steps it is step 200, and the run gained 3.3 dB.
    #[test]
    fn a_step_budget_measures_the_second_half_in_steps_and_a_time_budget_in_seconds() {
        let dir = std::env::temp_dir().join(format!("nerf-sweep-progress-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let lines: Vec<String> = [(100, 5.0, 12.0), (200, 10.0, 15.0), (300, 45.0, 18.0), (400, 60.0, 18.3)]
            .iter()
            .map(|&(step, t, p)| format!(r#"{{"step":{step},"elapsed_s":{t},"loss":0.1,"val_psnr":{p}}}"#))
            .chain(std::iter::once(r#"{"step":401,"elapsed_s":60.1,"loss":0.1}"#.to_string()))
            .collect();
        std::fs::write(dir.join("metrics.jsonl"), lines.join("\n")).expect("metrics");
        let judge = |budget: Budget| {
            let mut e = evidence(&dir, None, &read_validations(&dir), None, true, &budget);
            (e.finished, e.final_psnr, e.baseline_psnr) = (true, Some(18.3), Some(9.5));
            classify(&e, &Thresholds::default())
        };
        let by_steps = judge(Budget::Steps(400));
        assert_eq!(by_steps.outcome, Outcome::Ok, "{by_steps:?}");
        assert!((by_steps.second_half_gain.expect("gain") - 3.3).abs() < 1e-9);
        let by_time = judge(Budget::Seconds(60.0));
        assert_eq!(by_time.outcome, Outcome::Stalled, "{by_time:?}");
        assert!((by_time.second_half_gain.expect("gain") - 0.3).abs() < 1e-9);
        // The charts' curve is always against training time, validations only.
        assert_eq!(time_curve(&read_validations(&dir)), vec![(5.0, 12.0), (10.0, 15.0), (45.0, 18.0), (60.0, 18.3)]);
        std::fs::remove_dir_all(&dir).ok();
    }
}
