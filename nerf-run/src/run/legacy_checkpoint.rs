//! Reading `checkpoint.json` files of format 1 (before the model handed its shape and state
//! to the checkpoint): they named the model by optional `ngp` and `mpi` keys and stored NGP's
//! occupancy grid in keys of its own. [`upgrade`] turns one into the current form in memory;
//! nothing is rewritten on disk. This is the only place that still knows those keys.

use anyhow::{Context, Result};
use nerf_core::models::SceneModelConfig;
use nerf_core::models::mpi::MpiModelConfig;
use nerf_core::models::nerf::NerfModelConfig;
use nerf_core::models::ngp::NgpModelConfig;
use nerf_core::models::ngp::model::{CULLED, OCCUPANCY, OCCUPANCY_UPDATES};
use serde::Deserialize;

use crate::run::scene_checkpoint::SceneCheckpointInfo;

#[derive(Deserialize)]
struct FormatOne {
    step: usize,
    config: String,
    config_hash: String,
    weights: String,
    optimizer: String,
    rng_state: u64,
    lr_scale: f64,
    #[serde(default)]
    ngp: Option<NgpModelConfig>,
    #[serde(default)]
    mpi: Option<MpiModelConfig>,
    #[serde(default)]
    occupancy: Option<String>,
    #[serde(default)]
    occupancy_updates: usize,
    #[serde(default = "one")]
    culled: f64,
}

fn one() -> f64 {
    1.0
}

/// The current form of a format-1 `checkpoint.json`.
pub fn upgrade(value: serde_json::Value) -> Result<SceneCheckpointInfo> {
    let old: FormatOne = serde_json::from_value(value).context("not a format-1 checkpoint either")?;
    let mut state_values = std::collections::BTreeMap::new();
    let mut state_files = std::collections::BTreeMap::new();
    let model = match (old.ngp, old.mpi) {
        (Some(ngp), _) => {
            state_values.insert(OCCUPANCY_UPDATES.to_owned(), old.occupancy_updates as f64);
            state_values.insert(CULLED.to_owned(), old.culled);
            if let Some(file) = old.occupancy {
                state_files.insert(OCCUPANCY.to_owned(), file);
            }
            SceneModelConfig::Ngp(ngp)
        }
        (None, Some(mpi)) => SceneModelConfig::Mpi(mpi),
        (None, None) => {
            let config =
                nerf_core::config::load_config_str(&old.config, "checkpoint.json (format 1) config", &[])?.config;
            SceneModelConfig::Nerf(NerfModelConfig::from_run(&config))
        }
    };
    Ok(SceneCheckpointInfo {
        format: 1,
        step: old.step,
        config: old.config,
        config_hash: old.config_hash,
        weights: old.weights,
        optimizer: old.optimizer,
        rng_state: old.rng_state,
        lr_scale: old.lr_scale,
        model,
        state_values,
        state_files,
        lr_horizon: None,
        train_seconds: None,
        checksums: Default::default(),
        model_checksum: None,
    })
}
