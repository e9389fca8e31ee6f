//! Which data a run was fitted on: `RUN/data.json` records `data.path` as it resolved when the
//! fit started (absolute) and a fingerprint of what it held: the relative names and sizes of
//! its files, three folders deep (an image file: its name and size), hashed. The commands that
//! read a run (`eval`, `render`, `export`, `view`, `fit --resume`) check that `data.path`
//! resolves to the same data now: a relative path read from another working directory, where
//! it names another scene, is refused naming both folders, instead of scoring the model on the
//! wrong images. `--data` points a command at another copy on purpose and is not checked. Runs
//! written before `data.json` existed are not checked; run directories inside the data folder
//! (they hold `metrics.jsonl`) are not part of it.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nerf_core::config::RunConfig;
use serde::{Deserialize, Serialize};

use crate::run::checksum::checksum;

/// The file in a run directory.
pub const DATA_FILE: &str = "data.json";
/// The most files a fingerprint lists (a count read from the disk: the listing stops there).
pub const MAX_FILES: usize = 1_000_000;
/// Folder levels below `data.path` a fingerprint looks into (`lego/train/r_0.png`,
/// `capture/sparse/0/images.bin`).
const DEPTH: usize = 3;

/// Where the data was and what it held.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SceneData {
    /// `data.path` made absolute (and canonical).
    pub path: String,
    /// The checksum of the sorted `name size` lines of its files.
    pub fingerprint: String,
    pub files: usize,
}

/// Lists `dir` into `out` (at most [`MAX_FILES`] entries). What cannot be read (a dangling
/// link, a folder without permission) and hidden entries (`.DS_Store`, `.git`) are left out:
/// the fingerprint tells scenes apart, it does not audit the folder.
fn list(dir: &Path, rel: &Path, depth: usize, out: &mut Vec<(String, u64)>) {
    let Ok(entries) = std::fs::read_dir(dir) else { return };
    for entry in entries.flatten() {
        if out.len() >= MAX_FILES {
            return;
        }
        if entry.file_name().to_string_lossy().starts_with('.') {
            continue;
        }
        let name = rel.join(entry.file_name());
        let Ok(meta) = std::fs::metadata(entry.path()) else { continue };
        if meta.is_dir() {
            // A run directory inside the data folder (`--out CAPTURE/run`) changes as it is
            // written: it is not the data.
            if depth > 0 && !entry.path().join("metrics.jsonl").exists() {
                list(&entry.path(), &name, depth - 1, out);
            }
        } else {
            out.push((name.to_string_lossy().into_owned(), meta.len()));
        }
    }
}

/// What `path` (a data folder or an image file) resolves to now.
pub fn scene_data(path: &Path) -> Result<SceneData> {
    let abs: PathBuf = path.canonicalize().with_context(|| format!("cannot find the data {}", path.display()))?;
    let mut files = Vec::new();
    if abs.is_dir() {
        list(&abs, Path::new(""), DEPTH, &mut files);
    } else {
        let name = abs.file_name().map(|n| n.to_string_lossy().into_owned()).unwrap_or_default();
        files.push((name, std::fs::metadata(&abs).map(|m| m.len()).unwrap_or(0)));
    }
    files.sort();
    let text: String = files.iter().map(|(n, s)| format!("{n} {s}\n")).collect();
    Ok(SceneData { path: abs.display().to_string(), fingerprint: checksum(text.as_bytes()), files: files.len() })
}

/// Records the data `config` reads in `run` (nothing for the procedural scene).
pub fn record_scene_data(run: &Path, config: &RunConfig) -> Result<()> {
    if config.data.path.is_empty() {
        return Ok(());
    }
    let data = scene_data(Path::new(&config.data.path))?;
    nerf_data::atomic_write(&run.join(DATA_FILE), serde_json::to_string_pretty(&data)?.as_bytes())?;
    Ok(())
}

/// Refuses a `config` whose `data.path` no longer resolves to the data `run` was fitted on.
pub fn check_scene_data(run: &Path, config: &RunConfig) -> Result<()> {
    let file = run.join(DATA_FILE);
    let Ok(text) = std::fs::read_to_string(&file) else { return Ok(()) };
    let fitted: SceneData = serde_json::from_str(&text).with_context(|| format!("malformed {}", file.display()))?;
    if config.data.path.is_empty() {
        return Ok(());
    }
    let now = match scene_data(Path::new(&config.data.path)) {
        Ok(now) => now,
        Err(e) => bail!(
            "{}: it was fitted on {}, but data.path = {:?} does not resolve here ({e:#}): run the command from the \
             folder the fit ran in, or point it at the data with --data",
            run.display(),
            fitted.path,
            config.data.path
        ),
    };
    if now.fingerprint != fitted.fingerprint {
        bail!(
            "{}: it was fitted on {} ({} files), but data.path = {:?} resolves to {} ({} files, other names or sizes): \
             another scene. Run the command from the folder the fit ran in, or point it at a copy with --data",
            run.display(),
            fitted.path,
            fitted.files,
            config.data.path,
            now.path,
            now.files
        );
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fingerprint_sees_names_and_sizes_and_nothing_else() {
        let dir = std::env::temp_dir().join(format!("nerf-scene-data-{}", std::process::id()));
        let (a, b) = (dir.join("a"), dir.join("b"));
        for d in [&a, &b] {
            std::fs::create_dir_all(d.join("train")).expect("dir");
            std::fs::write(d.join("transforms.json"), "{}").expect("write");
            std::fs::write(d.join("train/r_0.png"), "png").expect("write");
        }
        let (fa, fb) = (scene_data(&a).expect("a"), scene_data(&b).expect("b"));
        assert_eq!((fa.fingerprint.clone(), fa.files), (fb.fingerprint.clone(), 2), "copies match");
        assert_ne!(fa.path, fb.path);
        std::fs::write(b.join("train/r_0.png"), "a longer png").expect("write");
        assert_ne!(scene_data(&b).expect("b").fingerprint, fa.fingerprint, "a size changed");
        std::fs::write(b.join("train/r_0.png"), "png").expect("write");
        std::fs::write(b.join(".DS_Store"), "finder").expect("write");
        assert_eq!(scene_data(&b).expect("b").fingerprint, fa.fingerprint, "hidden files are not the data");
        std::fs::write(b.join("train/r_1.png"), "png").expect("write");
        assert_ne!(scene_data(&b).expect("b").fingerprint, fa.fingerprint, "a file was added");
        std::fs::remove_dir_all(&dir).ok();
    }
}
