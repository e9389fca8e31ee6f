//! Bench suites (`nerf-cli bench --suite FILE`): the suite file's types, its loader and the
//! log-spaced validation times, and the points a bench writes (`results.jsonl`). Sweep suites
//! (`sweep/suite.rs`) are these plus seeds, grids and outcomes.

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::run::slug::{checked_name, run_folder};

/// The most validations a suite may ask for per run (`eval_points`): a count read from a file,
/// bounded before anything is allocated for it.
pub const MAX_EVAL_POINTS: usize = 64;

/// A bench suite.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct Suite {
    pub name: String,
    #[serde(default)]
    pub description: String,
    pub budget_seconds: f64,
    #[serde(default = "default_points")]
    pub eval_points: usize,
    pub runs: Vec<SuiteRun>,
}

fn default_points() -> usize {
    6
}

/// One run of a suite.
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct SuiteRun {
    pub label: String,
    pub config: String,
    #[serde(default)]
    pub set: Vec<String>,
    pub budget_seconds: Option<f64>,
    /// A reference script to run on this run's resolved config instead of nerf-cli.
    pub reference: Option<String>,
}

/// One line of `results.jsonl`: a validation point of one run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct BenchPoint {
    pub suite: String,
    pub label: String,
    /// Training seconds (validation excluded).
    pub elapsed_s: f64,
    pub step: u64,
    pub val_psnr: f64,
    pub val_ssim: Option<f64>,
    pub params: usize,
    pub peak_rss_mib: Option<f64>,
    /// Samples (rays or pixels) per training second.
    pub samples_per_s: Option<f64>,
    /// Seconds spent validating over the whole run.
    pub eval_seconds: f64,
}

/// Reads and checks a suite file.
pub fn load_suite(path: &Path) -> Result<Suite> {
    let text = std::fs::read_to_string(path).with_context(|| format!("cannot read suite {}", path.display()))?;
    let suite: Suite =
        toml::from_str(&text).map_err(|e| anyhow::anyhow!(crate::sweep::suite::toml_error(path, &text, &e)))?;
    if suite.runs.is_empty() {
        bail!("{}: the suite has no [[runs]]", path.display());
    }
    checked_name("suite name", &suite.name).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    // Each run writes `runs/<folder>`: two labels with one folder would overwrite each other.
    let mut folders = std::collections::HashMap::new();
    for run in &suite.runs {
        if let Some(b) = run.budget_seconds
            && !(b.is_finite() && b > 0.0)
        {
            bail!("{}: run {:?}: budget_seconds = {b} must be > 0", path.display(), run.label);
        }
        let folder = run_folder(&run.label).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        if let Some(other) = folders.insert(folder.clone(), &run.label) {
            bail!(
                "{}: runs {other:?} and {:?} would both write runs/{folder}: give them labels that differ in more \
                 than case and punctuation",
                path.display(),
                run.label
            );
        }
    }
    if !(suite.budget_seconds.is_finite() && suite.budget_seconds > 0.0) {
        bail!("{}: budget_seconds must be > 0", path.display());
    }
    if !(1..=MAX_EVAL_POINTS).contains(&suite.eval_points) {
        bail!("{}: eval_points = {} must lie in 1..={MAX_EVAL_POINTS}", path.display(), suite.eval_points);
    }
    Ok(suite)
}

/// Log-spaced evaluation times: `budget / 2^(k−1−i)` for `i < k`.
pub fn eval_times(budget: f64, points: usize) -> Vec<f64> {
    (0..points).map(|i| budget / 2f64.powi((points - 1 - i) as i32)).collect()
}
