//! Bench suites (`nerf-cli bench --suite FILE`): the bench's checks of the suite file (one type
//! with the sweep's, `suite.rs`), the log-spaced validation times, and the points a bench
//! writes (`results.jsonl`).

use std::path::Path;

use anyhow::{Context, Result, bail};
use serde::{Deserialize, Serialize};

use crate::charts::bench_chart::{Series, draw_charts};
use crate::run::slug::run_folder;
use crate::suite::read_suite;

pub use crate::suite::{MAX_EVAL_POINTS, Suite, SuiteRun};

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

/// Reads and checks a bench suite: the shared checks ([`read_suite`]), no sweep keys, a
/// `budget_seconds` above 0 for every run, and labels that name distinct run folders.
pub fn load_suite(path: &Path) -> Result<Suite> {
    let suite = read_suite(path)?;
    suite.refuse_keys(path, "bench", &["budget_steps", "seeds", "outcomes"], &["budget_steps", "seeds", "grid"])?;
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
    match suite.budget_seconds {
        Some(b) if b.is_finite() && b > 0.0 => {}
        _ => bail!("{}: budget_seconds must be > 0", path.display()),
    }
    Ok(suite)
}

/// A bench run's training seconds: its own budget or the suite's (present: [`load_suite`]).
pub fn run_budget(suite: &Suite, run: &SuiteRun) -> f64 {
    run.budget_seconds.or(suite.budget_seconds).unwrap_or(0.0)
}

/// Log-spaced evaluation times: `budget / 2^(k−1−i)` for `i < k`.
pub fn eval_times(budget: f64, points: usize) -> Vec<f64> {
    (0..points).map(|i| budget / 2f64.powi((points - 1 - i) as i32)).collect()
}

/// `bench --redraw DIR`: the charts of a finished bench, drawn again from `DIR/results.jsonl`
/// (after the chart code changed, say). A run's final PSNR is its last point's. Returns the
/// line to print.
pub fn redraw(dir: &Path) -> Result<String> {
    let path = dir.join("results.jsonl");
    let text = std::fs::read_to_string(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut name = None;
    let mut series: Vec<Series> = Vec::new();
    for (i, line) in text.lines().enumerate().filter(|(_, l)| !l.trim().is_empty()) {
        let at = || format!("{} line {}: not a bench point", path.display(), i + 1);
        let p: BenchPoint = serde_json::from_str(line).with_context(at)?;
        name.get_or_insert_with(|| p.suite.clone());
        let point = (p.elapsed_s.max(1e-3), p.val_psnr);
        match series.iter_mut().find(|s| s.label == p.label) {
            Some(s) => {
                s.points.push(point);
                s.final_psnr = p.val_psnr;
            }
            None => {
                series.push(Series { label: p.label, points: vec![point], params: p.params, final_psnr: p.val_psnr })
            }
        }
    }
    let name = name.with_context(|| format!("{} holds no bench point", path.display()))?;
    if !draw_charts(&series, dir, &name)? {
        bail!("no charts: DejaVu Sans not found (apt-get install fonts-dejavu-core)");
    }
    Ok(format!(
        "bench {name}: {} runs redrawn -> {} (psnr_vs_time.svg/.png, psnr_vs_params.svg/.png)",
        series.len(),
        dir.display()
    ))
}
