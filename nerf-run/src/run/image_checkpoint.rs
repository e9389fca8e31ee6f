//! Image-fit checkpoints: `checkpoint.bpk` (Burn's burnpack record of the coordinate field)
//! and `checkpoint.json` (step, the resolved config and its hash), both written atomically.

use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use nerf_core::config::{RunConfig, fnv1a, load_config, load_config_str};
use nerf_core::field::{CoordinateField, CoordinateFieldConfig};
use serde::{Deserialize, Serialize};

use crate::run::checksum::{checksum, read_checked};
use crate::run::run_dir::RunDir;

/// `checkpoint.json` of an image fit.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct CheckpointInfo {
    pub step: usize,
    /// The resolved config (TOML) and its hash.
    pub config: String,
    pub config_hash: String,
    pub weights: String,
    /// The weights file's checksum, verified on load (absent in files written before it).
    #[serde(default)]
    pub checksum: Option<String>,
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
        checksum: Some(checksum(&bytes)),
    };
    run.write("checkpoint.json", serde_json::to_string_pretty(&info)?.as_bytes())
}

/// The config a checkpoint stores (`stored`, its text), checked to be intact against its hash
/// and read with today's schema (so a key renamed since the checkpoint was written reads as
/// its new name).
pub fn stored_config(run: &Path, stored: &str, stored_hash: &str) -> Result<RunConfig> {
    if format!("{:016x}", fnv1a(stored)) != stored_hash {
        bail!("{}: the config stored in checkpoint.json does not match its hash", run.display());
    }
    let origin = format!("{} (checkpoint config)", run.join("checkpoint.json").display());
    Ok(load_config_str(stored, &origin, &[])?.config)
}

/// Checks that the config a checkpoint stores is intact ([`stored_config`]) and describes the
/// same run as `config` (the run's `config.toml`).
pub fn check_stored_config(run: &Path, stored: &str, stored_hash: &str, config: &RunConfig) -> Result<()> {
    if &stored_config(run, stored, stored_hash)? != config {
        bail!("{}: config.toml differs from the config its checkpoint was trained with", run.display());
    }
    Ok(())
}

/// Loads a run directory's model: its `config.toml` rebuilt on `device`, weights applied.
pub fn load_checkpoint_model(run: &Path, device: &Device) -> Result<(RunConfig, CoordinateField, CheckpointInfo)> {
    let loaded = load_config(&run.join("config.toml"), &[])?;
    let info_path = run.join("checkpoint.json");
    let info: CheckpointInfo = serde_json::from_str(
        &std::fs::read_to_string(&info_path).with_context(|| format!("cannot read {}", info_path.display()))?,
    )
    .with_context(|| format!("malformed {}", info_path.display()))?;
    check_stored_config(run, &info.config, &info.config_hash, &loaded.config)?;
    let weights = run.join(&info.weights);
    let bytes = read_checked(run, &info.weights, info.checksum.as_ref())?;
    let record = ModuleRecord::from_bytes(burn::tensor::Bytes::from_bytes_vec(bytes))
        .with_context(|| format!("{} is not a burnpack record", weights.display()))?;
    let model = CoordinateFieldConfig::from_run(&loaded.config, 2, 3)
        .init(device)
        .try_load_record(record)
        .with_context(|| format!("{} does not fit the model of config.toml", weights.display()))?;
    Ok((loaded.config, model, info))
}
