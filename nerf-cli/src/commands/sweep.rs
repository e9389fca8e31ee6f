//! `nerf-cli sweep --suite FILE [--jobs N] [--out DIR]`: a bench suite run over seeds and
//! grids of hyperparameters, each run judged ok, collapsed, slow, diverged, degraded or
//! stalled from its own metrics ([`nerf_run::sweep`]); writes `plan.json`, `runs/`, `logs/`,
//! `results.jsonl`, `table.md` and the pictures (`psnr_vs_time`, `failure_rate`, `final_psnr`, SVG and PNG).
//! Re-run with the same `--out`, it skips finished runs and restarts unfinished ones.
//!
//! `--emit slurm DIR` writes the same plan as a Slurm array job instead of running it
//! (`DIR/sweep.sbatch`, whose tasks call `--run-task I --out DIR`), and `--collect DIR` draws
//! the pictures of a folder a cluster filled.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, anyhow, bail};

use nerf_run::charts::sweep_charts::draw_sweep_charts;
use nerf_run::sweep::execute::{log_path, run_plan, run_task};
use nerf_run::sweep::outcome::Outcome;
use nerf_run::sweep::results::{CellResults, by_cell, gather, results_jsonl, table};
use nerf_run::sweep::slurm::{emit_slurm, write_plan};
use nerf_run::sweep::suite::{Plan, load_sweep_suite, plan};

/// Arguments of `sweep`.
#[derive(Debug, clap::Args)]
pub struct SweepArgs {
    /// The sweep suite (TOML): a bench suite plus `seeds` and `[runs.grid]` (configs/README.md).
    #[arg(long, value_name = "FILE", required_unless_present_any = ["collect", "run_task"])]
    pub suite: Option<PathBuf>,
    /// Runs at once, each its own process (default 1; with --emit slurm, the array's cap on
    /// running tasks, none by default).
    #[arg(long, value_name = "N")]
    pub jobs: Option<usize>,
    /// The sweep folder (default: sweep-results/<suite name>).
    #[arg(long, value_name = "DIR")]
    pub out: Option<PathBuf>,
    /// Write the sweep as a cluster job in DIR instead of running it (FORMAT: slurm).
    #[arg(
        long,
        num_args = 2,
        value_names = ["FORMAT", "DIR"],
        requires = "suite",
        conflicts_with_all = ["collect", "run_task", "out"]
    )]
    pub emit: Option<Vec<String>>,
    /// Write results.jsonl, table.md and the pictures of a sweep folder (one a cluster ran).
    #[arg(long, value_name = "DIR", conflicts_with_all = ["suite", "run_task", "out"])]
    pub collect: Option<PathBuf>,
    /// Run task INDEX of the plan in --out and nothing else (what the Slurm script calls).
    #[arg(long, value_name = "INDEX", requires = "out", conflicts_with = "suite")]
    pub run_task: Option<usize>,
}

fn read_plan(dir: &Path) -> Result<Plan> {
    let path = dir.join("plan.json");
    let text = std::fs::read_to_string(&path).with_context(|| {
        format!("{} holds no sweep plan (plan.json): run `nerf-cli sweep --suite` first", dir.display())
    })?;
    let plan: Plan = serde_json::from_str(&text).map_err(|e| anyhow!("{}: {e}", path.display()))?;
    plan.check().map_err(|e| anyhow!("{}: {e}", path.display()))?;
    Ok(plan)
}

/// Writes results.jsonl, table.md and the pictures; returns the per-config results.
fn write_results(plan: &Plan, out: &Path) -> Result<Vec<CellResults>> {
    let results = gather(plan, out);
    let cells = by_cell(&results);
    nerf_data::atomic_write(&out.join("results.jsonl"), results_jsonl(plan, &results)?.as_bytes())?;
    let table = table(plan, &cells);
    nerf_data::atomic_write(&out.join("table.md"), table.as_bytes())?;
    print!("{table}");
    let charts = if cells.iter().any(|c| c.runs.iter().any(|r| r.record.is_some())) {
        draw_sweep_charts(&cells, out, &plan.name)?
    } else {
        false
    };
    println!(
        "sweep {}: {} runs -> {} (results.jsonl, table.md{})",
        plan.name,
        results.len(),
        out.display(),
        if charts {
            ", psnr_vs_time, failure_rate and final_psnr as .svg and .png"
        } else {
            "; no pictures: no finished run, or DejaVu Sans not found (apt-get install fonts-dejavu-core)"
        }
    );
    Ok(cells)
}

pub(crate) fn sweep_command(args: &SweepArgs) -> Result<()> {
    if let Some(dir) = &args.collect {
        let plan = read_plan(dir)?;
        write_results(&plan, dir)?;
        return Ok(());
    }
    if let (Some(index), Some(out)) = (args.run_task, &args.out) {
        let plan = read_plan(out)?;
        let task = plan.tasks.get(index).ok_or_else(|| {
            anyhow!("{}: the plan has {} tasks; there is no task {index}", out.display(), plan.tasks.len())
        })?;
        let exe = std::env::current_exe().context("cannot find the nerf-cli executable")?;
        let (record, ran) = run_task(&plan, task, out, &exe)?;
        println!(
            "sweep {}: task {index} ({}): {} ({}){}",
            plan.name,
            task.id,
            record.outcome,
            record.detail,
            if ran { "" } else { ", finished earlier" }
        );
        if record.outcome == Outcome::Error {
            bail!("task {index} ({}) failed: see {}", task.id, log_path(out, task).display());
        }
        return Ok(());
    }
    let suite_path = args.suite.as_deref().ok_or_else(|| anyhow!("sweep needs --suite FILE (or --collect DIR)"))?;
    let suite = load_sweep_suite(suite_path)?;
    let plan = plan(&suite, suite_path)?;
    if let Some(emit) = &args.emit {
        let (format, dir) = (emit[0].as_str(), PathBuf::from(&emit[1]));
        if format != "slurm" {
            bail!("--emit {format}: the one format is `slurm`");
        }
        let exe = std::env::current_exe().context("cannot find the nerf-cli executable")?;
        let (dir, script) = emit_slurm(&plan, &dir, &exe, args.jobs.unwrap_or(0))?;
        println!(
            "sweep {}: {} runs as a Slurm array -> {}\n  sbatch {}\n  nerf-cli sweep --collect {}",
            plan.name,
            plan.tasks.len(),
            dir.display(),
            script.display(),
            dir.display()
        );
        return Ok(());
    }
    let out = args.out.clone().unwrap_or_else(|| PathBuf::from("sweep-results").join(&plan.name));
    write_plan(&plan, &out)?;
    let jobs = args.jobs.unwrap_or(1).max(1);
    eprintln!("sweep {}: {} runs, {jobs} at a time -> {}", plan.name, plan.tasks.len(), out.display());
    run_plan(&plan, &out, jobs)?;
    let cells = write_results(&plan, &out)?;
    let errors: usize = cells.iter().map(|c| c.count(Outcome::Error)).sum();
    if errors > 0 {
        bail!(
            "{errors} run(s) failed with an error, not a verdict on the method (see {}); \
             run the same command again to retry them",
            out.join("logs").display()
        );
    }
    Ok(())
}
