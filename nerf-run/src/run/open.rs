//! The opening every command that reads a finished run shares (`eval`, `render`, `export`,
//! `view`): the run's resolved `config.toml`, with `--data` pointing it at another copy of its
//! scene where the command takes one, checked to be a scene fit where the command needs one.

use std::path::Path;

use anyhow::{Context, Result, bail};
use nerf_core::config::{DataKind, RunConfig, load_config};

use crate::run::image_checkpoint::stored_config;
use crate::run::resume::config_differences;
use crate::run::scene_data::check_scene_data;

/// How `config` (a run's `config.toml`) differs from the config its `checkpoint.json` was
/// trained with, in the keys a resume may not change without `--force` (empty: unedited, or no
/// checkpoint to compare with). The stored config is verified against its hash first.
pub fn edits_since_checkpoint(run: &Path, config: &RunConfig) -> Result<Vec<String>> {
    let info_path = run.join("checkpoint.json");
    let Ok(text) = std::fs::read_to_string(&info_path) else { return Ok(Vec::new()) };
    let info: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("malformed {}", info_path.display()))?;
    let (Some(stored), Some(hash)) = (info["config"].as_str(), info["config_hash"].as_str()) else {
        return Ok(Vec::new());
    };
    Ok(config_differences(&stored_config(run, stored, hash)?, config))
}

/// `run/config.toml`, resolved as the run saved it, with the data path replaced by `data`
/// (refused for the procedural scene, which has no files); without `data`, `data.path` must
/// resolve to the data the run was fitted on (`scene_data.rs`). Its warnings are for the fit
/// that wrote it and are not repeated. A `config.toml` edited since the checkpoint was written is
/// refused naming the keys: the weights were trained with the checkpoint's config, and an edit
/// (of the data path, the background, the near plane) would be used unseen.
pub fn run_config(run: &Path, data: Option<&Path>) -> Result<RunConfig> {
    let mut config = load_config(&run.join("config.toml"), &[])?.config;
    let edits = edits_since_checkpoint(run, &config)?;
    if !edits.is_empty() {
        bail!(
            "{}: config.toml differs from the config its checkpoint was trained with in {} key(s): {}. Restore it \
             (checkpoint.json holds that config), or change keys through `fit --resume --set KEY=VALUE --force`",
            run.display(),
            edits.len(),
            edits.join("; ")
        );
    }
    if data.is_none() {
        check_scene_data(run, &config)?;
    }
    if let Some(d) = data {
        if config.data.kind == DataKind::Procedural {
            bail!(
                "--data points a run at another copy of its scene, but {} fits the procedural scene, which has no \
                 files",
                run.display()
            );
        }
        config.data.path = d.display().to_string();
    }
    Ok(config)
}

/// [`run_config`] of a scene fit: `command` (as the error names it) reads scene runs only.
pub fn scene_run_config(run: &Path, data: Option<&Path>, command: &str) -> Result<RunConfig> {
    let config = run_config(run, data)?;
    if !config.model.kind.is_scene() {
        bail!("{command} reads scene runs (NeRF, ngp, MPI); {} is an image fit (see its render.png)", run.display());
    }
    Ok(config)
}
