//! Scene-fit checkpoints, written so that a crash at any moment leaves a loadable one:
//! `model-<step>.bpk` and `optimizer-<step>.bpk` are written (atomically) first, then
//! `checkpoint.json` (atomically) names them with the step, the RNG state, the learning-rate
//! scale and the config hash; older step files are removed only after that.

use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::optim::AdamConfig;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use nerf_core::config::RunConfig;
use nerf_core::{NerfModelConfig, Rng, TrainState};
use serde::{Deserialize, Serialize};

use crate::RunDir;

/// `checkpoint.json` of a scene run.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct SceneCheckpointInfo {
    pub step: usize,
    /// The resolved config the checkpoint was trained with (TOML), and its hash.
    pub config: String,
    pub config_hash: String,
    pub weights: String,
    pub optimizer: String,
    pub rng_state: u64,
    pub lr_scale: f64,
}

/// Writes `state` as the run's checkpoint.
pub fn write_scene_checkpoint(run: &RunDir, config: &RunConfig, state: &TrainState) -> Result<()> {
    let weights = format!("model-{:07}.bpk", state.step);
    let optimizer = format!("optimizer-{:07}.bpk", state.step);
    let bytes = state.model.clone().into_record().into_bytes().context("cannot serialise the model")?;
    run.write(&weights, &bytes)?;
    let bytes = state.optim.into_bytes().context("cannot serialise the optimizer state")?;
    run.write(&optimizer, &bytes)?;
    let info = SceneCheckpointInfo {
        step: state.step,
        config: config.to_toml(),
        config_hash: config.hash_hex(),
        weights: weights.clone(),
        optimizer: optimizer.clone(),
        rng_state: state.rng.state(),
        lr_scale: state.lr_scale,
    };
    run.write("checkpoint.json", serde_json::to_string_pretty(&info)?.as_bytes())?;
    for entry in std::fs::read_dir(&run.path).with_context(|| format!("cannot list {}", run.path.display()))? {
        let name = entry?.file_name().to_string_lossy().into_owned();
        let old = (name.starts_with("model-") || name.starts_with("optimizer-")) && name.ends_with(".bpk");
        if old && name != weights && name != optimizer {
            let _ = std::fs::remove_file(run.path.join(&name));
        }
    }
    Ok(())
}

/// Reads `checkpoint.json` of a scene run.
pub fn read_info(run: &Path) -> Result<SceneCheckpointInfo> {
    let info_path = run.join("checkpoint.json");
    let text = std::fs::read_to_string(&info_path).with_context(|| format!("cannot read {}", info_path.display()))?;
    serde_json::from_str(&text).with_context(|| format!("malformed {}", info_path.display()))
}

/// Reads only the model of a scene run's checkpoint (what eval and render need), on
/// `device` without autodiff.
pub fn load_scene_model(run: &Path, config: &RunConfig, device: &Device) -> Result<(nerf_core::NerfModel, SceneCheckpointInfo)> {
    let info = read_info(run)?;
    let path = run.join(&info.weights);
    let bytes = std::fs::read(&path).with_context(|| format!("cannot read {}", path.display()))?;
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(bytes))
        .with_context(|| format!("{} is not a burnpack record", info.weights))?;
    let model = NerfModelConfig::from_run(config)
        .init(device)
        .try_load_record(record)
        .with_context(|| format!("{} does not fit the model of config.toml", info.weights))?;
    Ok((model, info))
}

/// Reads a scene run's checkpoint into a training state on `device` (for `config`, which must
/// describe the same model).
pub fn load_scene_checkpoint(run: &Path, config: &RunConfig, device: &Device) -> Result<(TrainState, SceneCheckpointInfo)> {
    let info_path = run.join("checkpoint.json");
    let info = read_info(run)?;
    let read = |name: &str| -> Result<Vec<u8>> {
        let p = run.join(name);
        std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))
    };
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(read(&info.weights)?))
        .with_context(|| format!("{} is not a burnpack record", info.weights))?;
    let model = NerfModelConfig::from_run(config)
        .init(&device.clone().autodiff())
        .try_load_record(record)
        .with_context(|| format!("{} does not fit the model of config.toml", info.weights))?;
    let optim = AdamConfig::new()
        .init()
        .from_bytes(Bytes::from_bytes_vec(read(&info.optimizer)?))
        .with_context(|| format!("{} is not an optimizer record", info.optimizer))?;
    if !info.lr_scale.is_finite() || info.lr_scale <= 0.0 {
        bail!("{}: lr_scale {} is invalid", info_path.display(), info.lr_scale);
    }
    let state = TrainState { model, optim, rng: Rng::from_state(info.rng_state), step: info.step, lr_scale: info.lr_scale };
    Ok((state, info))
}
