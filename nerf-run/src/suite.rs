//! The suite file: one type for `nerf-cli bench --suite` and `nerf-cli sweep --suite`.
//!
//! A suite names runs (`[[runs]]`: `label`, `config` relative to the suite file, `set`) and how
//! long each trains. A bench runs each once for `budget_seconds` and may give a run a
//! `reference` script; a sweep may budget in steps (`budget_steps`), repeat each run over
//! `seeds` and the cells of a `grid`, and judge the outcomes by `[outcomes]`. Both read the
//! same type with unknown keys refused; each command then refuses the keys that belong to the
//! other, naming the command that reads them ([`load_bench_suite`](crate::bench::load_suite),
//! [`load_sweep_suite`](crate::sweep::suite::load_sweep_suite)).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, anyhow, bail};
use serde::{Deserialize, Serialize};

use crate::run::slug::checked_name;
use crate::sweep::outcome::Thresholds;

/// The most validations a suite may ask for per run (`eval_points`): a count read from a file,
/// bounded before anything is allocated for it.
pub const MAX_EVAL_POINTS: usize = 64;

/// Seeds: a count (`8` = seeds 0…7) or a list.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(untagged)]
pub enum Seeds {
    Count(u32),
    List(Vec<i64>),
}

impl Seeds {
    /// How many seeds, without listing them.
    pub fn len(&self) -> usize {
        match self {
            Seeds::Count(n) => *n as usize,
            Seeds::List(v) => v.len(),
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The seeds.
    pub fn list(&self) -> Vec<i64> {
        match self {
            Seeds::Count(n) => (0..i64::from(*n)).collect(),
            Seeds::List(v) => v.clone(),
        }
    }
}

/// A suite file (bench or sweep).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    pub name: String,
    #[serde(default)]
    pub description: String,
    /// Training seconds per run (validation excluded).
    pub budget_seconds: Option<f64>,
    /// Sweeps: training steps per run instead of seconds (the same runs on every machine).
    pub budget_steps: Option<usize>,
    /// Validations per run.
    #[serde(default = "default_points")]
    pub eval_points: usize,
    /// Sweeps: the seeds of every run.
    pub seeds: Option<Seeds>,
    /// Sweeps: the outcome thresholds (the defaults of [`Thresholds`] when absent).
    pub outcomes: Option<Thresholds>,
    pub runs: Vec<SuiteRun>,
}

fn default_points() -> usize {
    6
}

/// One `[[runs]]` entry.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SuiteRun {
    pub label: String,
    pub config: String,
    #[serde(default)]
    pub set: Vec<String>,
    pub budget_seconds: Option<f64>,
    /// Sweeps.
    pub budget_steps: Option<usize>,
    /// Sweeps.
    pub seeds: Option<Seeds>,
    /// Sweeps: dotted config key → the values to try.
    #[serde(default)]
    pub grid: BTreeMap<String, Vec<toml::Value>>,
    /// Benches: a reference script to run on this run's resolved config instead of nerf-cli.
    pub reference: Option<String>,
}

impl Suite {
    /// The keys of `suite_keys` set at the top and of `run_keys` set in a run, as `key` or
    /// `run `LABEL`: key`.
    fn keys_set(&self, suite_keys: &[&str], run_keys: &[&str]) -> Vec<String> {
        let mut found = Vec::new();
        let top = [
            ("budget_steps", self.budget_steps.is_some()),
            ("seeds", self.seeds.is_some()),
            ("outcomes", self.outcomes.is_some()),
        ];
        found.extend(top.iter().filter(|(k, set)| *set && suite_keys.contains(k)).map(|(k, _)| (*k).to_owned()));
        for run in &self.runs {
            let keys = [
                ("budget_steps", run.budget_steps.is_some()),
                ("seeds", run.seeds.is_some()),
                ("grid", !run.grid.is_empty()),
                ("reference", run.reference.is_some()),
            ];
            found.extend(
                keys.iter()
                    .filter(|(k, set)| *set && run_keys.contains(k))
                    .map(|(k, _)| format!("run `{}`: {k}", run.label)),
            );
        }
        found
    }

    /// Refuses the keys of the other command: `suite_keys` at the top, `run_keys` in a run.
    pub fn refuse_keys(&self, path: &Path, command: &str, suite_keys: &[&str], run_keys: &[&str]) -> Result<()> {
        let found = self.keys_set(suite_keys, run_keys);
        if let Some(first) = found.first() {
            let other = if command == "bench" { "sweep" } else { "bench" };
            bail!(
                "{}: {first} is a `nerf-cli {other}` key, not read by `nerf-cli {command}` (run it with \
                 `nerf-cli {other} --suite`, or remove the key)",
                path.display()
            );
        }
        Ok(())
    }
}

/// A TOML error on one line: `FILE line N: message`.
pub fn toml_error(path: &Path, text: &str, e: &toml::de::Error) -> String {
    match e.span() {
        Some(span) => {
            let line = text[..span.start.min(text.len())].matches('\n').count() + 1;
            format!("{} line {line}: {}", path.display(), e.message())
        }
        None => format!("{}: {}", path.display(), e.message()),
    }
}

/// Reads a suite file and checks what bench and sweep share: some runs, a suite name that can
/// name a folder, `eval_points` in `1..=MAX_EVAL_POINTS`.
pub fn read_suite(path: &Path) -> Result<Suite> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read suite {}", path.display()))?;
    let suite: Suite = toml::from_str(&text).map_err(|e| anyhow!(toml_error(path, &text, &e)))?;
    let at = path.display();
    if suite.runs.is_empty() {
        bail!("{at}: the suite has no [[runs]]");
    }
    checked_name("suite name", &suite.name).map_err(|e| anyhow!("{at}: {e}"))?;
    if !(1..=MAX_EVAL_POINTS).contains(&suite.eval_points) {
        bail!("{at}: eval_points = {} must lie in 1..={MAX_EVAL_POINTS}", suite.eval_points);
    }
    Ok(suite)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_are_a_count_or_a_list() {
        let s: SuiteRun = toml::from_str("label = \"a\"\nconfig = \"x.toml\"\nseeds = 3").unwrap();
        assert_eq!(s.seeds.unwrap().list(), vec![0, 1, 2]);
        let s: SuiteRun = toml::from_str("label = \"a\"\nconfig = \"x.toml\"\nseeds = [5, 9]").unwrap();
        assert_eq!(s.seeds.unwrap().list(), vec![5, 9]);
    }

    #[test]
    fn each_command_refuses_the_others_keys_by_name() {
        let suite: Suite = toml::from_str(
            "name = \"s\"\nbudget_seconds = 1\nseeds = 2\n\
             [[runs]]\nlabel = \"a\"\nconfig = \"x.toml\"\nreference = \"r.py\"",
        )
        .unwrap();
        let p = Path::new("suite.toml");
        let bench =
            suite.refuse_keys(p, "bench", &["budget_steps", "seeds", "outcomes"], &["budget_steps", "seeds", "grid"]);
        let e = bench.expect_err("seeds is a sweep key").to_string();
        assert!(e.contains("seeds is a `nerf-cli sweep` key, not read by `nerf-cli bench`"), "{e}");
        let sweep = suite.refuse_keys(p, "sweep", &[], &["reference"]);
        let e = sweep.expect_err("reference is a bench key").to_string();
        assert!(e.contains("run `a`: reference is a `nerf-cli bench` key"), "{e}");
        assert!(suite.refuse_keys(p, "sweep", &["outcomes"], &["grid"]).is_ok());
    }
}
