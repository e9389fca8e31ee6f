//! What a sweep folder's finished tasks add up to: `results.jsonl` (one line per run and
//! validation point, with the run's seed, grid values and outcome), `table.md` (per config:
//! runs, outcomes, failure rate, final PSNR median and range) and the pictures
//! ([`crate::charts::sweep_charts`]).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;
use serde_json::json;

use crate::sweep::execute::{TaskRecord, read_record, read_validations, rejudge, run_dir, time_curve};
use crate::sweep::outcome::Outcome;
use crate::sweep::suite::{Plan, Task};

/// A task and what it left (None: not finished).
#[derive(Debug, Clone)]
pub struct TaskResult {
    pub task: Task,
    pub record: Option<TaskRecord>,
    pub curve: Vec<(f64, f64)>,
}

/// One config of the sweep (a run label and grid cell) over its seeds.
#[derive(Debug, Clone)]
pub struct CellResults {
    pub name: String,
    pub label: String,
    pub grid: Vec<(String, toml::Value)>,
    pub runs: Vec<TaskResult>,
}

impl CellResults {
    /// Finished runs with outcome `o`.
    pub fn count(&self, o: Outcome) -> usize {
        self.runs.iter().filter(|r| r.record.as_ref().is_some_and(|x| x.outcome == o)).count()
    }

    /// Finished runs (an `error` is not one).
    pub fn finished(&self) -> usize {
        self.runs.iter().filter(|r| r.record.as_ref().is_some_and(|x| x.outcome != Outcome::Error)).count()
    }

    /// Failed finished runs over finished runs (None with none finished).
    pub fn failure_rate(&self) -> Option<f64> {
        let n = self.finished();
        let failed = Outcome::ALL.iter().filter(|o| o.is_failure()).map(|&o| self.count(o)).sum::<usize>();
        (n > 0).then(|| failed as f64 / n as f64)
    }

    /// Final PSNRs of the finished runs.
    pub fn finals(&self) -> Vec<f64> {
        self.runs.iter().filter_map(|r| r.record.as_ref()?.final_psnr.filter(|p| p.is_finite())).collect()
    }
}

/// Reads every task's record and curve from the sweep folder `out`, each finished run judged
/// again with the plan's thresholds ([`rejudge`]).
pub fn gather(plan: &Plan, out: &Path) -> Vec<TaskResult> {
    plan.tasks
        .iter()
        .map(|t| {
            // An `error` is shown too (it is not "finished", so a resume reruns it).
            let validations = read_validations(&run_dir(out, t));
            let record = read_record(out, t).map(|r| rejudge(plan, out, t, r, &validations));
            TaskResult { task: t.clone(), record, curve: time_curve(&validations) }
        })
        .collect()
}

/// Groups results by config (label and grid cell), in plan order.
pub fn by_cell(results: &[TaskResult]) -> Vec<CellResults> {
    let mut cells: Vec<CellResults> = Vec::new();
    for r in results {
        let name = r.task.cell();
        match cells.iter_mut().find(|c| c.name == name) {
            Some(c) => c.runs.push(r.clone()),
            None => cells.push(CellResults {
                name,
                label: r.task.label.clone(),
                grid: r.task.grid.clone(),
                runs: vec![r.clone()],
            }),
        }
    }
    cells
}

/// `results.jsonl`: a line per validation point of every finished run (a run without any has
/// one line with `val_psnr` null).
pub fn results_jsonl(plan: &Plan, results: &[TaskResult]) -> Result<String> {
    let mut out = String::new();
    for r in results {
        let Some(rec) = &r.record else { continue };
        let grid: BTreeMap<&str, &toml::Value> = r.task.grid.iter().map(|(k, v)| (k.as_str(), v)).collect();
        let line = |elapsed: Option<f64>, psnr: Option<f64>| {
            json!({
                "suite": plan.name, "run": r.task.id, "label": r.task.label, "cell": r.task.cell(),
                "grid": grid, "seed": r.task.seed, "outcome": rec.outcome, "elapsed_s": elapsed, "val_psnr": psnr,
                "final_psnr": rec.final_psnr, "baseline_psnr": rec.baseline_psnr, "steps": rec.steps,
            })
        };
        let lines: Vec<serde_json::Value> = if r.curve.is_empty() {
            vec![line(None, None)]
        } else {
            r.curve.iter().map(|&(t, p)| line(Some(t), Some(p))).collect()
        };
        for l in lines {
            out.push_str(&serde_json::to_string(&l)?);
            out.push('\n');
        }
    }
    Ok(out)
}

/// The median of `v` (sorted in place); None when empty.
pub fn median(v: &mut [f64]) -> Option<f64> {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    (n > 0).then(|| if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) })
}

/// `table.md`: per config, its runs' outcomes and final PSNRs.
pub fn table(plan: &Plan, cells: &[CellResults]) -> String {
    let t = &plan.thresholds;
    let mut s = format!(
        "Sweep `{}`: outcomes per config (collapsed: under {} dB above the best constant image or below it, \
         and gaining under {} dB over the second half; slow: as low but still rising; degraded: ending over {} dB \
         below its best validation; stalled: {}; diverged: stopped by the guard or over {} rollbacks).\n\n\
         | config | runs | ok | collapsed | diverged | degraded | stalled | slow | error | failure rate | \
         final PSNR median [min, max] | constant image | mean steps |\n\
         |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
        plan.name,
        t.collapse_db,
        t.rise_db,
        t.degrade_db,
        if t.stall_db > 0.0 { format!("under {} dB gained over the second half", t.stall_db) } else { "off".into() },
        t.max_rollbacks
    );
    for c in cells {
        let mut finals = c.finals();
        let range = match (median(&mut finals), finals.first(), finals.last()) {
            (Some(m), Some(lo), Some(hi)) => format!("{m:.2} [{lo:.2}, {hi:.2}]"),
            _ => "—".into(),
        };
        let baselines: Vec<f64> = c.runs.iter().filter_map(|r| r.record.as_ref()?.baseline_psnr).collect();
        let baseline = baselines.first().map(|b| format!("{b:.2}")).unwrap_or_else(|| "—".into());
        let steps: Vec<usize> = c.runs.iter().filter_map(|r| r.record.as_ref().map(|x| x.steps)).collect();
        let mean_steps = match steps.len() {
            0 => "—".to_owned(),
            n => (steps.iter().sum::<usize>() / n).to_string(),
        };
        let pending = c.runs.len() - c.runs.iter().filter(|r| r.record.is_some()).count();
        s.push_str(&format!(
            "| {} | {}{} | {} | {} | {} | {} | {} | {} | {} | {} | {range} | {baseline} | {mean_steps} |\n",
            c.name,
            c.runs.len(),
            if pending > 0 { format!(" ({pending} pending)") } else { String::new() },
            c.count(Outcome::Ok),
            c.count(Outcome::Collapsed),
            c.count(Outcome::Diverged),
            c.count(Outcome::Degraded),
            c.count(Outcome::Stalled),
            c.count(Outcome::Slow),
            c.count(Outcome::Error),
            c.failure_rate().map(|r| format!("{:.0} %", 100.0 * r)).unwrap_or_else(|| "—".into()),
        ));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), Some(2.0));
        assert_eq!(median(&mut [4.0, 1.0, 2.0, 3.0]), Some(2.5));
        assert_eq!(median(&mut []), None);
    }
}
