//! Checkpoints: `checkpoint.bpk` (Burn's burnpack record of the model) and `checkpoint.json`
//! (step and the hash of the resolved config), both written atomically.

use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use nerf_core::CoordinateField;
use nerf_core::config::RunConfig;
use serde::{Deserialize, Serialize};

use crate::RunDir;

/// `checkpoint.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CheckpointInfo {
    pub step: usize,
    /// The resolved config (TOML) and its hash.
    pub config: String,
    pub config_hash: String,
    pub weights: String,
}

/// Writes the model and its info atomically (weights first, so the info never names
/// weights that are not on disk).
pub fn write_checkpoint(run: &RunDir, step: usize, config: &RunConfig, model: &CoordinateField) -> Result<()> {
    let bytes = model.clone().into_record().into_bytes().context("cannot serialise the model")?;
    run.write("checkpoint.bpk", &bytes)?;
    let info = CheckpointInfo {
        step,
        config: config.to_toml(),
        config_hash: config.hash_hex(),
        weights: "checkpoint.bpk".into(),
    };
    run.write("checkpoint.json", serde_json::to_string_pretty(&info)?.as_bytes())
}

/// Loads a run directory's model: its `config.toml` rebuilt on `device`, weights applied.
pub fn load_checkpoint_model(run: &Path, device: &Device) -> Result<(RunConfig, CoordinateField, CheckpointInfo)> {
    let loaded = nerf_core::config::load_config(&run.join("config.toml"), &[])?;
    let info_path = run.join("checkpoint.json");
    let info: CheckpointInfo = serde_json::from_str(
        &std::fs::read_to_string(&info_path).with_context(|| format!("cannot read {}", info_path.display()))?,
    )
    .with_context(|| format!("malformed {}", info_path.display()))?;
    let hash = loaded.config.hash_hex();
    if hash != info.config_hash {
        bail!("{}: config hash {hash} does not match the checkpoint's {}", run.display(), info.config_hash);
    }
    let weights = run.join(&info.weights);
    let bytes = std::fs::read(&weights).with_context(|| format!("cannot read {}", weights.display()))?;
    let record = ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
        .with_context(|| format!("{} is not a burnpack record", weights.display()))?;
    let model = nerf_core::CoordinateFieldConfig::from_run(&loaded.config, 2, 3)
        .init(device)
        .try_load_record(record)
        .with_context(|| format!("{} does not fit the model of config.toml", weights.display()))?;
    Ok((loaded.config, model, info))
}
