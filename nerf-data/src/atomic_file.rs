//! Atomic file writes: the bytes go to a temporary file in the same folder, are flushed to
//! disk, then renamed over the destination. A reader (or a crash) sees either the old file or
//! the complete new one, never a half-written file.

use std::io::Write;
use std::path::{Path, PathBuf};

use crate::DataError;

fn temp_path(path: &Path) -> PathBuf {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "out".to_owned());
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

#[cfg(test)]
mod tests {
    use super::*;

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
