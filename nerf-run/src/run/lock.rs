//! One writer per run directory: `fit` (new or resumed) holds `RUN/.lock`, which names its
//! process id, while it writes; a second writer is refused with a message naming the holder.
//! A lock whose process no longer runs (a killed fit) is taken over. Readers (`eval`, `render`,
//! `view`, `export`) take no lock. Where `/proc` is missing every lock counts as held.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};

/// The lock file's name in a run directory.
pub const LOCK_FILE: &str = ".lock";

/// A held lock, released (the file removed) when dropped by the guard that took it.
#[derive(Debug)]
pub struct RunLock {
    path: PathBuf,
    /// False for a guard of a lock this process already held (it leaves the file).
    owner: bool,
}

fn alive(pid: u32) -> bool {
    !Path::new("/proc/self").exists() || Path::new("/proc").join(pid.to_string()).exists()
}

impl RunLock {
    /// Takes `dir`'s lock, or shares it when this process already holds it.
    pub fn acquire(dir: &Path) -> Result<Self> {
        let path = dir.join(LOCK_FILE);
        let me = std::process::id();
        for _ in 0..3 {
            match std::fs::OpenOptions::new().write(true).create_new(true).open(&path) {
                Ok(mut f) => {
                    writeln!(f, "{me}").with_context(|| format!("cannot write {}", path.display()))?;
                    return Ok(Self { path, owner: true });
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    let text = std::fs::read_to_string(&path).unwrap_or_default();
                    match text.trim().parse::<u32>() {
                        Ok(pid) if pid == me => return Ok(Self { path, owner: false }),
                        Ok(pid) if alive(pid) => bail!(
                            "{} is being written by process {pid} (its lock {}): wait for it to finish or stop it",
                            dir.display(),
                            path.display()
                        ),
                        // A killed writer's lock, or one being written this instant: take it over
                        // if it is still the one read.
                        _ => {
                            if std::fs::read_to_string(&path).unwrap_or_default() == text {
                                let _ = std::fs::remove_file(&path);
                            }
                        }
                    }
                }
                Err(e) => return Err(e).with_context(|| format!("cannot create {}", path.display())),
            }
        }
        bail!("{}: cannot take its lock {} (it keeps changing)", dir.display(), path.display())
    }
}

impl Drop for RunLock {
    fn drop(&mut self) {
        if self.owner {
            let _ = std::fs::remove_file(&self.path);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_holder_is_named_a_dead_one_taken_over_and_the_owner_shares_it() {
        let dir = std::env::temp_dir().join(format!("nerf-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let lock = dir.join(LOCK_FILE);
        {
            let held = RunLock::acquire(&dir).expect("free");
            assert_eq!(std::fs::read_to_string(&lock).expect("lock").trim(), std::process::id().to_string());
            let shared = RunLock::acquire(&dir).expect("this process holds it");
            drop(shared);
            assert!(lock.is_file(), "a shared guard leaves the lock");
            drop(held);
        }
        assert!(!lock.exists(), "released");
        // Process 1 always runs; no process has pid 4194304 (above Linux's pid_max).
        std::fs::write(&lock, "1\n").expect("write");
        let e = RunLock::acquire(&dir).expect_err("held by pid 1");
        assert!(e.to_string().contains("process 1 "), "{e}");
        std::fs::write(&lock, "4194304\n").expect("write");
        let taken = RunLock::acquire(&dir).expect("a dead holder's lock is taken over");
        assert_eq!(std::fs::read_to_string(&lock).expect("lock").trim(), std::process::id().to_string());
        drop(taken);
        std::fs::remove_dir_all(&dir).ok();
    }
}
