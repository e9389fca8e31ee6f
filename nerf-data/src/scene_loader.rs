//! Picks the loader for a folder by its layout.

use std::path::Path;

use crate::{DataError, LoadOptions, SceneSplit, Split, load_blender, load_instant_ngp, load_llff};

/// The scene layouts this crate reads.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SceneFormat {
    Blender,
    InstantNgp,
    Llff,
}

/// Detects the layout of `path`: `transforms_train.json` (Blender), `transforms.json` or a
/// `.json` file (instant-ngp), `poses_bounds.npy` (LLFF).
pub fn detect_format(path: &Path) -> Result<SceneFormat, DataError> {
    if path.is_file() && path.extension().is_some_and(|e| e == "json") {
        return Ok(SceneFormat::InstantNgp);
    }
    if !path.exists() {
        return Err(DataError::NotFound { path: path.to_path_buf() });
    }
    if ["train", "val", "test"].iter().any(|s| path.join(format!("transforms_{s}.json")).is_file()) {
        Ok(SceneFormat::Blender)
    } else if path.join("transforms.json").is_file() {
        Ok(SceneFormat::InstantNgp)
    } else if path.join("poses_bounds.npy").is_file() {
        Ok(SceneFormat::Llff)
    } else {
        Err(DataError::UnknownLayout { path: path.to_path_buf() })
    }
}

/// Loads one split of the scene at `path` in `format`.
pub fn load_scene(path: &Path, format: SceneFormat, split: Split, options: &LoadOptions) -> Result<SceneSplit, DataError> {
    match format {
        SceneFormat::Blender => load_blender(path, split, options),
        SceneFormat::InstantNgp => load_instant_ngp(path, split, options),
        SceneFormat::Llff => load_llff(path, split, options),
    }
}
