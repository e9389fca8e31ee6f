//! Atomic file writes: the bytes go to a temporary file in the same folder, are flushed to
//! disk, then renamed over the destination. A reader (or a crash) sees either the old file or
//! the complete new one, never a half-written file.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::error::DataError;

fn temp_path(path: &Path) -> PathBuf {
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_else(|| "out".to_owned());
    path.with_file_name(format!(".{name}.tmp-{}", std::process::id()))
}

/// Writes `bytes` to `path` atomically (temporary file + fsync + rename).
pub fn atomic_write(path: &Path, bytes: &[u8]) -> Result<(), DataError> {
    atomic_write_with(path, |file| file.write_all(bytes))
}

/// Writes to `path` atomically through `fill`, which receives the temporary file.
pub fn atomic_write_with<F>(path: &Path, fill: F) -> Result<(), DataError>
where
    F: FnOnce(&mut std::fs::File) -> std::io::Result<()>,
{
    let err = |source| DataError::Write { path: path.to_path_buf(), source };
    let tmp = temp_path(path);
    let result = (|| {
        let mut file = std::fs::File::create(&tmp)?;
        fill(&mut file)?;
        file.flush()?;
        file.sync_all()?;
        std::fs::rename(&tmp, path)
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result.map_err(err)
}

/// Removes the temporary files of writes that a killed process left in `dir`
/// (`.<name>.tmp-<pid>` whose process no longer runs; Linux's `/proc` tells, elsewhere nothing
/// is removed). Returns the names removed.
pub fn remove_stale_temporaries(dir: &Path) -> Vec<String> {
    let Ok(entries) = std::fs::read_dir(dir) else { return Vec::new() };
    let mut removed = Vec::new();
    for entry in entries.filter_map(Result::ok) {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = name.strip_prefix('.').and_then(|n| n.rsplit_once(".tmp-")).map(|(_, pid)| pid) else {
            continue;
        };
        let running = Path::new("/proc").join(pid).exists() || !Path::new("/proc/self").exists();
        if pid.parse::<u32>().is_ok() && !running && std::fs::remove_file(entry.path()).is_ok() {
            removed.push(name);
        }
    }
    removed
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn stale_temporaries_of_dead_processes_are_removed_and_live_ones_kept() {
        let dir = std::env::temp_dir().join(format!("nerf-atomic-stale-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        // No process has pid 4194304 (above Linux's pid_max); this process is alive.
        let dead = format!(".model.bpk.tmp-{}", 4_194_304);
        let live = format!(".model.bpk.tmp-{}", std::process::id());
        for name in [&dead, &live, &"model.bpk".to_owned()] {
            std::fs::write(dir.join(name), b"x").expect("write");
        }
        assert_eq!(remove_stale_temporaries(&dir), vec![dead.clone()]);
        assert!(!dir.join(&dead).exists() && dir.join(&live).exists() && dir.join("model.bpk").exists());
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn replaces_whole_file_and_leaves_no_temporary() {
        let dir = std::env::temp_dir().join(format!("nerf-atomic-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("a.txt");
        atomic_write(&path, b"first version, long").expect("write 1");
        atomic_write(&path, b"second").expect("write 2");
        assert_eq!(std::fs::read(&path).expect("read"), b"second");
        let leftovers: Vec<_> = std::fs::read_dir(&dir)
            .expect("list")
            .filter_map(|e| e.ok())
            .filter(|e| e.file_name().to_string_lossy().contains(".tmp-"))
            .collect();
        assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn failed_fill_keeps_the_old_file() {
        let dir = std::env::temp_dir().join(format!("nerf-atomic-fail-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("temp dir");
        let path = dir.join("keep.txt");
        atomic_write(&path, b"good").expect("write");
        let result = atomic_write_with(&path, |f| {
            f.write_all(b"partial")?;
            Err(std::io::Error::other("disk full"))
        });
        assert!(result.is_err());
        assert_eq!(std::fs::read(&path).expect("read"), b"good");
        std::fs::remove_dir_all(&dir).ok();
    }
}
