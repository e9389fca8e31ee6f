//! `nerf-cli bench --suite configs/bench/SUITE.toml [--out DIR]`: runs a suite's configs one
//! after another on this machine, each in its own process (so peak memory is per run), under
//! the same training-time budget, validating at log-spaced training times (validation time
//! is excluded from training time and reported apart). Writes `results.jsonl`,
//! `psnr_vs_time.{svg,png}`, `psnr_vs_params.{svg,png}` and `table.md`.
//!
//! Suite format (TOML, unknown keys rejected; the sweep's type, `nerf_run::suite`, whose
//! sweep-only keys `budget_steps`, `seeds`, `outcomes` and `grid` a bench refuses by name):
//! ```toml
//! name = "image"
//! budget_seconds = 30      # training seconds per run
//! eval_points = 6          # validations at budget/2^5, …, budget/2, budget
//! [[runs]]
//! label = "PE L=8"
//! config = "../image-pe.toml"     # relative to the suite file
//! set = ["model.encoding.num_frequencies=8"]
//! budget_seconds = 60             # optional per-run override
//! reference = "../../bench/reference/nerf_reference.py"   # optional: see below
//! ```
//!
//! A run with `reference` runs that script (relative to the suite) instead of nerf-cli, on the
//! same resolved config (`--config RUN_DIR/config.toml --out RUN_DIR`): the PyTorch reference
//! of the same NeRF, whose `metrics.jsonl` and `summary.json` have nerf-cli's format, so its
//! curve lands on the same chart. It runs when `$NERF_PYTHON` (default `python3`) can
//! `import torch`, and is skipped with a message otherwise.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nerf_run::bench::{BenchPoint, eval_times, load_suite, redraw, run_budget};
use nerf_run::charts::bench_chart::{Series, draw_charts};
use nerf_run::run::metrics_line::read_metrics;
use nerf_run::run::slug::run_folder;
use nerf_run::run::summary::Summary;

/// Arguments of `bench`.
#[derive(Debug, clap::Args)]
pub struct BenchArgs {
    /// The suite (TOML).
    #[arg(long, value_name = "FILE", required_unless_present = "redraw")]
    pub suite: Option<PathBuf>,
    /// Redraw the charts of a finished bench from its DIR/results.jsonl (nothing is trained)
    #[arg(long, value_name = "DIR", conflicts_with_all = ["suite", "out"])]
    pub redraw: Option<PathBuf>,
    /// Output folder (default: bench-results/<suite name>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
}

/// The Python that runs reference scripts, if it can import torch; else why not.
fn reference_python() -> std::result::Result<String, String> {
    let python = std::env::var("NERF_PYTHON").unwrap_or_else(|_| "python3".to_owned());
    match std::process::Command::new(&python).args(["-c", "import torch"]).output() {
        Ok(o) if o.status.success() => Ok(python),
        Ok(o) => Err(format!(
            "{python} cannot import torch ({})",
            String::from_utf8_lossy(&o.stderr).lines().last().unwrap_or("").trim()
        )),
        Err(e) => Err(format!("cannot run {python}: {e}")),
    }
}

pub(crate) fn bench_command(args: &BenchArgs) -> Result<()> {
    if let Some(dir) = &args.redraw {
        println!("{}", redraw(dir)?);
        return Ok(());
    }
    let suite_path = args.suite.as_deref().context("--suite FILE or --redraw DIR")?;
    let suite = load_suite(suite_path)?;
    let base = suite_path.parent().unwrap_or(Path::new("."));
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("bench-results").join(&suite.name));
    std::fs::create_dir_all(out.join("runs")).with_context(|| format!("cannot create {}", out.display()))?;
    let exe = std::env::current_exe().context("cannot find the nerf-cli executable")?;
    let mut points = Vec::new();
    let mut summaries = Vec::new();
    for run in &suite.runs {
        let budget = run_budget(&suite, run);
        let times = eval_times(budget, suite.eval_points);
        let run_dir = out.join("runs").join(run_folder(&run.label)?);
        if run_dir.exists() {
            std::fs::remove_dir_all(&run_dir).with_context(|| format!("cannot clear {}", run_dir.display()))?;
        }
        let config = base.join(&run.config);
        let at = times.iter().map(|t| format!("{t}")).collect::<Vec<_>>().join(", ");
        let mut sets = run.set.clone();
        sets.extend([
            format!("train.max_seconds={budget}"),
            "eval.every=0".to_owned(),
            format!("eval.at_seconds=[{at}]"),
        ]);
        let mut cmd = match &run.reference {
            None => {
                let mut cmd = std::process::Command::new(&exe);
                cmd.arg("fit").arg("--config").arg(&config).arg("--out").arg(&run_dir).arg("--quiet");
                for s in &sets {
                    cmd.arg("--set").arg(s);
                }
                cmd
            }
            Some(script) => {
                let python = match reference_python() {
                    Ok(p) => p,
                    Err(why) => {
                        eprintln!("bench {}: skipping the reference run `{}`: {why}", suite.name, run.label);
                        continue;
                    }
                };
                let resolved = nerf_core::config::load_config(&config, &sets)?.config;
                std::fs::create_dir_all(&run_dir).with_context(|| format!("cannot create {}", run_dir.display()))?;
                nerf_data::atomic_write(&run_dir.join("config.toml"), resolved.to_toml().as_bytes())?;
                let mut cmd = std::process::Command::new(python);
                cmd.arg(base.join(script)).arg("--config").arg(run_dir.join("config.toml")).arg("--out").arg(&run_dir);
                cmd
            }
        };
        eprintln!("bench {}: {} ({budget} s)", suite.name, run.label);
        let status = cmd.status().with_context(|| format!("cannot start {}", exe.display()))?;
        if !status.success() {
            bail!(
                "bench run `{}` ({}) failed; its run directory is {}",
                run.label,
                config.display(),
                run_dir.display()
            );
        }
        let summary: Summary = serde_json::from_str(
            &std::fs::read_to_string(run_dir.join("summary.json"))
                .with_context(|| format!("no summary in {}", run_dir.display()))?,
        )?;
        for m in read_metrics(&run_dir) {
            let Some(psnr) = m.val_psnr else { continue };
            points.push(BenchPoint {
                suite: suite.name.clone(),
                label: run.label.clone(),
                elapsed_s: if m.elapsed_s.is_nan() { 0.0 } else { m.elapsed_s },
                step: m.step,
                val_psnr: psnr,
                val_ssim: m.val_ssim,
                params: summary.params,
                peak_rss_mib: summary.peak_rss_mib,
                samples_per_s: m.throughput(),
                eval_seconds: summary.eval_seconds,
            });
        }
        summaries.push((run.label.clone(), summary));
    }
    let mut jsonl = String::new();
    for p in &points {
        jsonl.push_str(&serde_json::to_string(p)?);
        jsonl.push('\n');
    }
    nerf_data::atomic_write(&out.join("results.jsonl"), jsonl.as_bytes())?;
    let series: Vec<Series> = summaries
        .iter()
        .map(|(label, s)| Series {
            label: label.clone(),
            points: points.iter().filter(|p| &p.label == label).map(|p| (p.elapsed_s.max(1e-3), p.val_psnr)).collect(),
            params: s.params,
            final_psnr: s.final_psnr,
        })
        .collect();
    let charts = draw_charts(&series, &out, &suite.name)?;
    let mut table = String::from(
        "| run | params | steps | train s | eval s | final val PSNR | SSIM | samples/s | peak MiB |\n\
         |---|---|---|---|---|---|---|---|---|\n",
    );
    for (label, s) in &summaries {
        table.push_str(&format!(
            "| {label} | {} | {} | {:.1} | {:.1} | {:.2} | {} | {:.0} | {} |\n",
            s.params,
            s.steps,
            s.train_seconds,
            s.eval_seconds,
            s.final_psnr,
            s.final_ssim.map(|v| format!("{v:.3}")).unwrap_or_else(|| "—".into()),
            s.samples_per_s,
            s.peak_rss_mib.map(|v| format!("{v:.0}")).unwrap_or_else(|| "—".into()),
        ));
    }
    nerf_data::atomic_write(&out.join("table.md"), table.as_bytes())?;
    print!("{table}");
    println!(
        "bench {}: {} runs -> {} (results.jsonl, table.md{})",
        suite.name,
        summaries.len(),
        out.display(),
        if charts {
            ", psnr_vs_time.svg/.png, psnr_vs_params.svg/.png"
        } else {
            "; no charts: DejaVu Sans not found (apt-get install fonts-dejavu-core)"
        }
    );
    Ok(())
}
