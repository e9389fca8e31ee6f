//! A run directory: `config.toml`, `metrics.jsonl`, `summary.json`, renders and checkpoints.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::run::lock::RunLock;
use crate::run::metrics_line::MetricsLine;

/// Removes what killed writes left behind in `dir` (see `nerf_data::remove_stale_temporaries`).
fn remove_stale(dir: &Path) {
    let removed = nerf_data::remove_stale_temporaries(dir);
    if !removed.is_empty() {
        eprintln!(
            "{}: removed {} temporary file(s) of killed writes: {}",
            dir.display(),
            removed.len(),
            removed.join(", ")
        );
    }
}

/// An open run directory.
#[derive(Debug)]
pub struct RunDir {
    pub path: PathBuf,
    metrics: std::io::BufWriter<std::fs::File>,
    /// The directory's lock, held while it is open for writing.
    _lock: RunLock,
}

impl RunDir {
    /// Creates `out`, or `runs/<stem>` (then `runs/<stem>-2`, `-3`, …) when `out` is None.
    /// Refuses a directory that already holds a run, so nothing is overwritten.
    pub fn create(out: Option<&Path>, stem: &str) -> Result<Self> {
        let path = match out {
            Some(p) => p.to_path_buf(),
            None => {
                let base = PathBuf::from("runs").join(stem);
                let mut candidate = base.clone();
                let mut k = 2;
                while candidate.exists() {
                    candidate = PathBuf::from(format!("{}-{k}", base.display()));
                    k += 1;
                }
                candidate
            }
        };
        if path.join("config.toml").exists() || path.join("metrics.jsonl").exists() {
            bail!("{} already holds a run; choose another --out (nothing was overwritten)", path.display());
        }
        std::fs::create_dir_all(&path).with_context(|| format!("cannot create run directory {}", path.display()))?;
        let lock = RunLock::acquire(&path)?;
        remove_stale(&path);
        let file = std::fs::File::create(path.join("metrics.jsonl"))
            .with_context(|| format!("cannot create {}", path.join("metrics.jsonl").display()))?;
        Ok(Self { path, metrics: std::io::BufWriter::new(file), _lock: lock })
    }

    /// Reopens an existing run directory to continue it (`metrics.jsonl` is appended to). Both
    /// constructors take the directory's lock ([`RunLock`]): a second writer is refused.
    pub fn open_existing(path: &Path) -> Result<Self> {
        if !path.join("config.toml").is_file() {
            bail!("{} is not a run directory (no config.toml)", path.display());
        }
        let lock = RunLock::acquire(path)?;
        remove_stale(path);
        let file = std::fs::OpenOptions::new()
            .append(true)
            .create(true)
            .open(path.join("metrics.jsonl"))
            .with_context(|| format!("cannot open {}", path.join("metrics.jsonl").display()))?;
        Ok(Self { path: path.to_path_buf(), metrics: std::io::BufWriter::new(file), _lock: lock })
    }

    /// A path inside the run directory.
    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// Writes `name` atomically.
    pub fn write(&self, name: &str, bytes: &[u8]) -> Result<()> {
        nerf_data::atomic_write(&self.file(name), bytes)?;
        Ok(())
    }

    /// Appends one JSON line to `metrics.jsonl` and flushes it.
    pub fn log_metrics(&mut self, line: &MetricsLine) -> Result<()> {
        writeln!(self.metrics, "{}", line.to_json()).context("cannot write metrics.jsonl")?;
        self.metrics.flush().context("cannot write metrics.jsonl")?;
        Ok(())
    }
}
