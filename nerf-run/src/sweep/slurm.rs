//! `--emit slurm DIR`: the sweep as a Slurm array job. `DIR/sweep.sbatch` runs task
//! `$SLURM_ARRAY_TASK_ID` of `DIR/plan.json` with `nerf-cli sweep --run-task I --out DIR`:
//! the same run directories, outcomes and skip-if-finished rule as a local sweep, so a
//! requeued or re-submitted array redoes only what is unfinished, and
//! `nerf-cli sweep --collect DIR` draws the same pictures. `DIR/tasks.tsv` lists the tasks.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::sweep::suite::{Budget, Plan, literal};

/// `DIR/plan.json` (the folder made if missing): what `--run-task` and `--collect` read, for a
/// local sweep and a Slurm array alike.
pub fn write_plan(plan: &Plan, dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    nerf_data::atomic_write(&dir.join("plan.json"), serde_json::to_string_pretty(plan)?.as_bytes())?;
    Ok(())
}

/// `--emit slurm DIR`: writes `plan.json`, the `logs/` folder (Slurm opens each task's
/// `--output` file there before the script runs: found on a real slurmd, "Could not open stdout
/// file"), `sweep.sbatch` (running `exe`) and `tasks.tsv` into `dir`, which is refused where
/// it cannot be pasted into `#SBATCH` lines. Returns the absolute folder and the script.
pub fn emit_slurm(plan: &Plan, dir: &Path, exe: &Path, jobs: usize) -> Result<(PathBuf, PathBuf)> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let dir = dir.canonicalize().with_context(|| format!("cannot resolve {}", dir.display()))?;
    // `#SBATCH` lines are not shell: the folder is pasted there unquoted.
    let shown = dir.display().to_string();
    if shown.chars().any(|c| c.is_control() || c.is_whitespace() || "'\"$`\\".contains(c)) {
        bail!(
            "--emit slurm {shown:?}: the sweep folder goes into #SBATCH lines, unquoted; use a path without spaces, \
             quotes, $, ` or \\"
        );
    }
    write_plan(plan, &dir)?;
    let logs = dir.join("logs");
    std::fs::create_dir_all(&logs).with_context(|| format!("cannot create {}", logs.display()))?;
    let script = dir.join("sweep.sbatch");
    nerf_data::atomic_write(&script, sbatch_script(plan, exe, &dir, jobs).as_bytes())?;
    nerf_data::atomic_write(&dir.join("tasks.tsv"), tasks_tsv(plan).as_bytes())?;
    Ok((dir, script))
}

/// `s` quoted for a POSIX shell.
pub fn shell_quote(s: &str) -> String {
    format!("'{}'", s.replace('\'', "'\\''"))
}

/// The array job script. `exe` is the nerf-cli executable and `dir` the sweep folder, both
/// absolute (cluster nodes see the same paths on a shared file system); `jobs` caps the tasks
/// running at once (0: no cap).
pub fn sbatch_script(plan: &Plan, exe: &Path, dir: &Path, jobs: usize) -> String {
    let n = plan.tasks.len();
    // Training time, plus loading and validation (a few times the budget at worst), plus slack;
    // a step budget's time is unknown here: 2 hours.
    let longest = plan
        .tasks
        .iter()
        .map(|t| match t.budget {
            Budget::Seconds(s) => 3.0 * s,
            Budget::Steps(_) => 7200.0,
        })
        .fold(0.0, f64::max);
    let limit_minutes = (longest / 60.0).ceil() as u64 + 15;
    let cap = if jobs > 0 { format!("%{jobs}") } else { String::new() };
    let dir_s = dir.display().to_string();
    format!(
        "#!/bin/bash\n\
         # nerf-cli sweep `{name}`: {n} runs as a Slurm array, written by `nerf-cli sweep --emit slurm`.\n\
         #   sbatch {script}\n\
         #   nerf-cli sweep --collect {dir_q}      # results.jsonl, table.md and the pictures\n\
         #SBATCH --job-name=nerf-sweep-{slug}\n\
         #SBATCH --array=0-{last}{cap}\n\
         #SBATCH --cpus-per-task=2\n\
         #SBATCH --time={limit_minutes}\n\
         #SBATCH --output={dir_s}/logs/slurm-%A_%a.out\n\
         set -euo pipefail\n\
         mkdir -p {logs}\n\
         exec {exe} sweep --run-task \"${{SLURM_ARRAY_TASK_ID:?run this script with sbatch}}\" --out {dir_q}\n",
        name = plan.name,
        script = shell_quote(&format!("{dir_s}/sweep.sbatch")),
        dir_q = shell_quote(&dir_s),
        slug = crate::run::slug::slug(&plan.name),
        last = n.saturating_sub(1),
        logs = shell_quote(&format!("{dir_s}/logs")),
        exe = shell_quote(&exe.display().to_string()),
    )
}

/// `tasks.tsv`: index, run id, label, seed and grid values of every task.
pub fn tasks_tsv(plan: &Plan) -> String {
    let mut s = String::from("index\trun\tlabel\tseed\tgrid\n");
    for t in &plan.tasks {
        let grid: Vec<String> = t.grid.iter().map(|(k, v)| format!("{k}={}", literal(v))).collect();
        let seed = t.seed.map(|v| v.to_string()).unwrap_or_else(|| "-".into());
        s.push_str(&format!("{}\t{}\t{}\t{seed}\t{}\n", t.index, t.id, t.label, grid.join(" ")));
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shell_quoting_survives_quotes_and_spaces() {
        assert_eq!(shell_quote("a b"), "'a b'");
        assert_eq!(shell_quote("it's"), "'it'\\''s'");
    }
}
