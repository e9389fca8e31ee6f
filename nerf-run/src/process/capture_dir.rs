//! The capture folder `process` writes, staged: everything goes to a hidden folder beside
//! `--out` (`.NAME.partial`), which is renamed to `--out` when every stage succeeded. A
//! failure removes the staged folder and keeps COLMAP's log beside `--out` (`NAME.colmap.log`),
//! so no half-written capture is ever where a finished one is expected.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

use crate::run::slug::checked_name;

/// The log COLMAP's and ffmpeg's output goes to, inside the capture.
pub const LOG_FILE: &str = "colmap.log";

/// A capture being written (see the module doc).
#[derive(Debug)]
pub struct StagedCapture {
    out: PathBuf,
    staging: PathBuf,
}

impl StagedCapture {
    /// Creates the staging folder for `out`, which must not exist yet; a staging folder left
    /// by a killed run is removed first.
    pub fn create(out: &Path) -> Result<Self> {
        let name = out
            .file_name()
            .and_then(|n| n.to_str())
            .with_context(|| format!("--out {} names no folder", out.display()))?;
        checked_name("--out", name)?;
        if out.exists() {
            bail!("--out {} exists: choose a new folder for the capture (nothing was written)", out.display());
        }
        let parent = match out.parent() {
            Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
            _ => PathBuf::from("."),
        };
        if !parent.is_dir() {
            bail!("--out {}: its folder {} does not exist", out.display(), parent.display());
        }
        let staging = parent.join(format!(".{name}.partial"));
        if staging.exists() {
            std::fs::remove_dir_all(&staging)
                .with_context(|| format!("removing {} left by an earlier run", staging.display()))?;
        }
        std::fs::create_dir(&staging).with_context(|| format!("creating {}", staging.display()))?;
        Ok(Self { out: out.to_path_buf(), staging })
    }

    /// The folder being written.
    pub fn dir(&self) -> &Path {
        &self.staging
    }

    /// Where COLMAP's log is written while the capture is staged.
    pub fn log_path(&self) -> PathBuf {
        self.staging.join(LOG_FILE)
    }

    /// Moves the finished capture to `--out`.
    pub fn finish(self) -> Result<()> {
        if self.out.exists() {
            bail!("{} appeared while processing; the capture stays in {}", self.out.display(), self.staging.display());
        }
        std::fs::rename(&self.staging, &self.out)?;
        Ok(())
    }

    /// Removes the staged capture; returns where its log was kept (`NAME.colmap.log` beside
    /// `--out`), if it had one.
    pub fn abandon(self) -> Option<PathBuf> {
        let log = self.log_path();
        let kept = log.is_file().then(|| {
            let name = self.out.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
            self.staging.with_file_name(format!("{name}.{LOG_FILE}"))
        });
        let kept = kept.filter(|k| std::fs::rename(&log, k).is_ok());
        let _ = std::fs::remove_dir_all(&self.staging);
        kept
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_capture_appears_only_when_finished_and_a_failure_keeps_the_log() {
        let root = std::env::temp_dir().join(format!("nerf-staged-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let out = root.join("cap");
        let s = StagedCapture::create(&out).unwrap();
        std::fs::write(s.dir().join("x"), b"1").unwrap();
        assert!(!out.exists(), "nothing at --out while staged");
        s.finish().unwrap();
        assert!(out.join("x").is_file());
        assert!(StagedCapture::create(&out).unwrap_err().to_string().contains("exists"));

        let out2 = root.join("cap2");
        let s = StagedCapture::create(&out2).unwrap();
        std::fs::write(s.log_path(), b"colmap said").unwrap();
        let log = s.abandon().unwrap();
        assert_eq!(log, root.join("cap2.colmap.log"));
        assert_eq!(std::fs::read(&log).unwrap(), b"colmap said");
        assert!(!out2.exists() && !root.join(".cap2.partial").exists());
        assert!(StagedCapture::create(&root.join("a b")).is_err(), "names go through the one rule");
        let _ = std::fs::remove_dir_all(&root);
    }
}
