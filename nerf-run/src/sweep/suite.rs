//! A sweep suite and its plan: the suite file (`suite.rs`, one type with the bench's: `name`,
//! `budget_seconds`, `eval_points`, `[[runs]]` with `label`, `config`, `set`) with seeds and
//! grids, expanded into one task per
//! run × grid cell × seed. The plan (`plan.json` in the sweep folder) is what every task, a
//! local one or a Slurm array task, runs from: absolute config paths, the full `--set` list,
//! and a fingerprint of the resolved config that tells a finished task from a stale one.
//!
//! ```toml
//! name = "image-lr"
//! budget_seconds = 60             # or budget_steps = 2000 (per run too)
//! eval_points = 6                 # validations at budget/2^5, …, budget/2, budget (steps: every budget/6)
//! seeds = 8                       # or a list: [0, 1, 2]; per run too
//! [outcomes]                      # optional; these are the defaults
//! collapse_db = 1.0
//! stall_db = 0.5
//! rise_db = 0.1
//! degrade_db = 1.0
//! max_rollbacks = 1
//! [[runs]]
//! label = "PE"
//! config = "../image-pe.toml"     # relative to the suite file
//! set = ["train.steps=100000"]
//! [runs.grid]                     # the product of these lists, in key order
//! "train.lr" = [1e-3, 5e-3, 2e-2]
//! ```

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};
use nerf_core::config::load_config;
use serde::{Deserialize, Serialize};

use crate::bench::eval_times;
use crate::run::slug::{checked_name, slug};
use crate::suite::read_suite;
use crate::sweep::outcome::Thresholds;

/// The most seeds one run of a sweep may list or count.
pub const MAX_SEEDS: usize = 10_000;
/// The most runs a sweep suite may expand into.
pub const MAX_TASKS: usize = 100_000;

pub use crate::suite::{Seeds, Suite as SweepSuite, SuiteRun as SweepRun, toml_error};

/// One run of the plan: a config with its grid values and seed.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
pub struct Task {
    pub index: usize,
    /// The run directory's name under `runs/`.
    pub id: String,
    pub label: String,
    /// The grid cell: `(key, value)` in key order (empty without a grid).
    pub grid: Vec<(String, toml::Value)>,
    /// The seed set on the config (None: the config's own).
    pub seed: Option<i64>,
    /// The config file, absolute.
    pub config: PathBuf,
    /// Every `--set` the task's fit gets (the run's, the grid's, the seed, the budget and the
    /// validation times).
    pub sets: Vec<String>,
    pub budget: Budget,
    /// FNV-1a of the resolved config: a finished task with another fingerprint is rerun.
    pub fingerprint: String,
}

impl Task {
    /// `label` and the grid values: what the pictures and tables call this task's config.
    pub fn cell(&self) -> String {
        let mut s = self.label.clone();
        for (k, v) in &self.grid {
            s.push_str(&format!(" {}={}", short_key(k), literal(v)));
        }
        s
    }
}

/// How long each run trains.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq)]
#[serde(rename_all = "lowercase")]
pub enum Budget {
    /// Training seconds (`train.max_seconds`), validating at `budget/2^(k−1)`, …, `budget`.
    Seconds(f64),
    /// Training steps (`train.steps`), validating every `steps/k` steps.
    Steps(usize),
}

impl Budget {
    /// The `--set`s that impose it with `points` validations.
    fn sets(self, points: usize) -> Vec<String> {
        match self {
            Budget::Seconds(b) => {
                let at = eval_times(b, points).iter().map(|t| format!("{t}")).collect::<Vec<_>>().join(", ");
                vec![format!("train.max_seconds={b}"), "eval.every=0".to_owned(), format!("eval.at_seconds=[{at}]")]
            }
            Budget::Steps(n) => vec![
                format!("train.steps={n}"),
                "train.max_seconds=0".to_owned(),
                format!("eval.every={}", n.div_ceil(points).max(1)),
                "eval.at_seconds=[]".to_owned(),
            ],
        }
    }
}

/// The budget a run's or a suite's keys give, if any (both at once is an error).
fn budget_of(seconds: Option<f64>, steps: Option<usize>, at: &str) -> Result<Option<Budget>> {
    match (seconds, steps) {
        (Some(_), Some(_)) => bail!("{at}: give budget_seconds or budget_steps, not both"),
        (Some(b), None) if !(b.is_finite() && b > 0.0) => bail!("{at}: budget_seconds = {b} must be > 0"),
        (None, Some(0)) => bail!("{at}: budget_steps must be ≥ 1"),
        (Some(b), None) => Ok(Some(Budget::Seconds(b))),
        (None, Some(n)) => Ok(Some(Budget::Steps(n))),
        (None, None) => Ok(None),
    }
}

/// The last part of a dotted key (`train.lr` → `lr`).
pub fn short_key(key: &str) -> &str {
    key.rsplit('.').next().unwrap_or(key)
}

/// A TOML value as `--set` takes it (strings quoted).
pub fn literal(v: &toml::Value) -> String {
    match v {
        toml::Value::String(s) => format!("{s:?}"),
        other => other.to_string(),
    }
}

/// The expanded suite: what `plan.json` holds.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
pub struct Plan {
    pub name: String,
    pub description: String,
    /// The suite file it was expanded from.
    pub suite: PathBuf,
    pub thresholds: Thresholds,
    pub tasks: Vec<Task>,
}

impl Plan {
    /// Checks what a plan read back from `plan.json` names: its name and every task id by the
    /// rule of [`checked_name`] (each id becomes `runs/<id>` and `logs/<id>.log`, and a run
    /// directory is cleared before its task runs), the ids distinct, each index its place.
    pub fn check(&self) -> Result<()> {
        checked_name("sweep name", &self.name)?;
        let mut ids = std::collections::HashSet::new();
        for (i, t) in self.tasks.iter().enumerate() {
            checked_name("task id", &t.id)?;
            if !ids.insert(t.id.as_str()) {
                bail!("task id {:?} appears twice", t.id);
            }
            if t.index != i {
                bail!("task {:?} has index {} at position {i}", t.id, t.index);
            }
        }
        Ok(())
    }
}

/// Reads and checks a sweep suite: the shared checks ([`read_suite`]), no bench keys, the
/// outcome thresholds, a budget for every run, grid values, and the bounded seed and task
/// counts.
pub fn load_sweep_suite(path: &Path) -> Result<SweepSuite> {
    let suite = read_suite(path)?;
    suite.refuse_keys(path, "sweep", &[], &["reference"])?;
    let at = path.display();
    let mut tasks = 0usize;
    suite.outcomes.clone().unwrap_or_default().check().map_err(|e| anyhow!("{at}: [outcomes] {e}"))?;
    let default = budget_of(suite.budget_seconds, suite.budget_steps, &at.to_string())?;
    for run in &suite.runs {
        let own = budget_of(run.budget_seconds, run.budget_steps, &format!("{at}: run `{}`", run.label))?;
        if own.or(default).is_none() {
            bail!("{at}: run `{}` has no budget: set budget_seconds or budget_steps", run.label);
        }
        for (key, values) in &run.grid {
            if values.is_empty() {
                bail!("{at}: run `{}`: grid key `{key}` has no values", run.label);
            }
            if let Some(v) = values.iter().find(|v| matches!(v, toml::Value::Array(_) | toml::Value::Table(_))) {
                bail!("{at}: run `{}`: grid key `{key}`: {v} is not a single value", run.label);
            }
        }
        let seeds = run.seeds.as_ref().or(suite.seeds.as_ref());
        let count = seeds.map_or(1, Seeds::len);
        if count == 0 {
            bail!("{at}: run `{}`: no seeds", run.label);
        }
        if count > MAX_SEEDS {
            bail!("{at}: run `{}`: {count} seeds; at most {MAX_SEEDS}", run.label);
        }
        // Counted before the plan expands them (saturating: a product of file-given counts).
        let cells = run.grid.values().fold(1usize, |n, v| n.saturating_mul(v.len()));
        tasks = tasks.saturating_add(cells.saturating_mul(count));
        if tasks > MAX_TASKS {
            bail!("{at}: the suite expands into more than {MAX_TASKS} runs (grid cells × seeds): split it");
        }
    }
    Ok(suite)
}

/// Every grid cell of `grid`: the product of its lists, in key order.
fn cells(grid: &BTreeMap<String, Vec<toml::Value>>) -> Vec<Vec<(String, toml::Value)>> {
    let mut out = vec![Vec::new()];
    for (key, values) in grid {
        out = out
            .into_iter()
            .flat_map(|cell: Vec<(String, toml::Value)>| {
                values.iter().map(move |v| {
                    let mut c = cell.clone();
                    c.push((key.clone(), v.clone()));
                    c
                })
            })
            .collect();
    }
    out
}

/// Expands `suite` (read from `path`) into its tasks, checking that every task's config
/// resolves (a bad key or value is reported before anything runs).
pub fn plan(suite: &SweepSuite, path: &Path) -> Result<Plan> {
    let base = path.parent().unwrap_or(Path::new("."));
    let mut tasks = Vec::new();
    let mut ids = std::collections::HashSet::new();
    for run in &suite.runs {
        let at = path.display().to_string();
        let budget = budget_of(run.budget_seconds, run.budget_steps, &at)?
            .or(budget_of(suite.budget_seconds, suite.budget_steps, &at)?)
            .ok_or_else(|| anyhow!("{at}: run `{}` has no budget", run.label))?;
        let config = base.join(&run.config);
        let config = config.canonicalize().with_context(|| {
            format!("{}: run `{}`: cannot find config {}", path.display(), run.label, config.display())
        })?;
        let seeds: Vec<Option<i64>> = match run.seeds.as_ref().or(suite.seeds.as_ref()) {
            Some(s) => s.list().into_iter().map(Some).collect(),
            None => vec![None],
        };
        for cell in cells(&run.grid) {
            for &seed in &seeds {
                let mut sets = run.set.clone();
                sets.extend(cell.iter().map(|(k, v)| format!("{k}={}", literal(v))));
                sets.extend(seed.map(|s| format!("seed={s}")));
                sets.extend(budget.sets(suite.eval_points));
                let resolved = load_config(&config, &sets)
                    .with_context(|| format!("{}: run `{}`", path.display(), run.label))?
                    .config;
                let mut id = slug(&run.label);
                for (k, v) in &cell {
                    id.push_str(&format!("_{}-{}", slug(short_key(k)), slug(&literal(v).replace('"', ""))));
                }
                if let Some(s) = seed {
                    id.push_str(&format!("_s{s}"));
                }
                checked_name("task id", &id).map_err(|e| anyhow!("{}: run `{}`: {e}", path.display(), run.label))?;
                if !ids.insert(id.clone()) {
                    bail!("{}: two runs are both named `{id}`: give them different labels", path.display());
                }
                tasks.push(Task {
                    index: tasks.len(),
                    id,
                    label: run.label.clone(),
                    grid: cell.clone(),
                    seed,
                    config: config.clone(),
                    sets,
                    budget,
                    fingerprint: resolved.hash_hex(),
                });
            }
        }
    }
    Ok(Plan {
        name: suite.name.clone(),
        description: suite.description.clone(),
        suite: path.canonicalize().unwrap_or_else(|_| path.to_path_buf()),
        thresholds: suite.outcomes.clone().unwrap_or_default(),
        tasks,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_grid_expands_to_the_product_of_its_lists_in_key_order() {
        let grid: BTreeMap<String, Vec<toml::Value>> = toml::from_str(
            r#""train.lr" = [0.001, 0.01]
               "model.nerf.density_activation" = ["relu", "softplus", "trunc_exp"]"#,
        )
        .unwrap();
        let c = cells(&grid);
        assert_eq!(c.len(), 6);
        assert_eq!(c[0][0].0, "model.nerf.density_activation");
        assert_eq!(literal(&c[0][0].1), "\"relu\"");
        assert_eq!(literal(&c[1][1].1), "0.01");
        assert_eq!(literal(&c[5][0].1), "\"trunc_exp\"");
        assert_eq!(cells(&BTreeMap::new()), vec![Vec::new()]);
    }
}
