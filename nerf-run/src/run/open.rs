//! The opening every command that reads a finished run shares (`eval`, `render`, `export`,
//! `view`): the run's resolved `config.toml`, with `--data` pointing it at another copy of its
//! scene where the command takes one, checked to be a scene fit where the command needs one.

use std::path::Path;

use anyhow::{Result, bail};
use nerf_core::config::{DataKind, RunConfig, load_config};

/// `run/config.toml`, resolved as the run saved it, with the data path replaced by `data`
/// (refused for the procedural scene, which has no files). Its warnings are for the fit that
/// wrote it and are not repeated.
pub fn run_config(run: &Path, data: Option<&Path>) -> Result<RunConfig> {
    let mut config = load_config(&run.join("config.toml"), &[])?.config;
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
