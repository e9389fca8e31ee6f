//! Scene-fit checkpoints, written so that a crash at any moment leaves a loadable one:
//! `model-<step>.bpk`, `optimizer-<step>.bpk` and one `<name>-<step>.bin` per blob of the
//! model's state (NGP: `occupancy`) are written (atomically) first, then `checkpoint.json`
//! (atomically) names them with the step, the RNG state, the learning-rate scale, the config
//! and the model's resolved shape (tagged by kind); older step files are removed only after
//! that. Nothing here knows one model from another: the model hands over its shape and state.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::prelude::*;
use burn::tensor::Bytes;
use nerf_core::config::RunConfig;
use nerf_core::models::{ModelState, SceneModel, SceneModelConfig};
use nerf_core::train::{TrainState, optimizer};
use nerf_data::Rng;
use serde::{Deserialize, Serialize};

use crate::run::checksum::{checksum, read_checked};
use crate::run::legacy_checkpoint;
use crate::run::run_dir::RunDir;

/// The `format` of the `checkpoint.json` this release writes (format 1 had per-model keys).
pub const CHECKPOINT_FORMAT: u32 = 2;

/// `checkpoint.json` of a scene run.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct SceneCheckpointInfo {
    pub format: u32,
    pub step: usize,
    /// The resolved config the checkpoint was trained with (TOML), and its FNV-1a hash.
    pub config: String,
    pub config_hash: String,
    pub weights: String,
    pub optimizer: String,
    pub rng_state: u64,
    pub lr_scale: f64,
    /// The model's resolved shape (`"auto"` sizes resolved): eval and render rebuild the
    /// model from this, without the scene.
    pub model: SceneModelConfig,
    /// The model's state beside its weights: small values, and the file of each blob.
    #[serde(default)]
    pub state_values: BTreeMap<String, f64>,
    #[serde(default)]
    pub state_files: BTreeMap<String, String>,
    /// Steps over which the learning rate decays, fixed when the run started (a resume that
    /// extends `train.steps` keeps it). Absent in format 1: the stored config's.
    #[serde(default)]
    pub lr_horizon: Option<usize>,
    /// Seconds trained before this checkpoint, over every attempt (`train.lr_decay_seconds`'s
    /// clock). Absent in checkpoints written before it: 0.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub train_seconds: Option<f64>,
    /// The checksum of every file above ([`checksum`](crate::run::checksum::checksum)),
    /// verified when the checkpoint is read. Absent in format 1.
    #[serde(default)]
    pub checksums: BTreeMap<String, String>,
    /// The checksum of `model` as JSON, verified before the model is built: an edited or
    /// damaged shape (a `grid_resolution` of 10⁵) is refused instead of allocated. Absent in
    /// checkpoints written before it (their shape is bounded by its parameter count only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub model_checksum: Option<String>,
}

/// The checksum of a resolved shape, as `checkpoint.json` records it.
fn shape_checksum(model: &SceneModelConfig) -> String {
    checksum(&serde_json::to_vec(model).unwrap_or_default())
}

/// A step file of any checkpoint: `<word>-<7 digits>.bpk` or `.bin`.
fn is_step_file(name: &str) -> bool {
    let Some((stem, ext)) = name.rsplit_once('.') else { return false };
    let Some((word, digits)) = stem.rsplit_once('-') else { return false };
    matches!(ext, "bpk" | "bin")
        && !word.is_empty()
        && word.chars().all(|c| c.is_ascii_lowercase() || c == '_')
        && digits.len() == 7
        && digits.chars().all(|c| c.is_ascii_digit())
}

/// Writes `state` as the run's checkpoint: the step files, then `checkpoint.json`, then reads
/// everything back and checks it; only then are the previous checkpoint's files removed. On
/// any failure the files this call wrote are removed and the previous checkpoint stays whole.
pub fn write_scene_checkpoint(run: &RunDir, config: &RunConfig, state: &TrainState) -> Result<()> {
    let mut written = Vec::new();
    let result = write_and_verify(run, config, state, &mut written);
    if result.is_err() {
        let kept = read_info(&run.path).ok();
        for name in &written {
            let referenced = kept.as_ref().is_some_and(|k| k.files().any(|f| f == name));
            if !referenced {
                let _ = std::fs::remove_file(run.path.join(name));
            }
        }
        return result;
    }
    let info = read_info(&run.path)?;
    let keep: Vec<&String> = info.files().collect();
    for entry in std::fs::read_dir(&run.path).with_context(|| format!("cannot list {}", run.path.display()))? {
        let name = entry?.file_name().to_string_lossy().into_owned();
        if is_step_file(&name) && !keep.contains(&&name) {
            let _ = std::fs::remove_file(run.path.join(&name));
        }
    }
    Ok(())
}

fn write_and_verify(run: &RunDir, config: &RunConfig, state: &TrainState, written: &mut Vec<String>) -> Result<()> {
    let weights = format!("model-{:07}.bpk", state.step);
    let optimizer = format!("optimizer-{:07}.bpk", state.step);
    let mut checksums = BTreeMap::new();
    let mut put = |name: &str, bytes: &[u8]| -> Result<()> {
        written.push(name.to_owned());
        run.write(name, bytes)?;
        checksums.insert(name.to_owned(), checksum(bytes));
        Ok(())
    };
    put(&weights, &state.model.record_bytes()?)?;
    let model_state = state.model.state();
    let mut state_files = BTreeMap::new();
    for (name, blob) in &model_state.blobs {
        let file = format!("{name}-{:07}.bin", state.step);
        put(&file, blob)?;
        state_files.insert(name.clone(), file);
    }
    put(&optimizer, &state.optim.into_bytes().context("cannot serialise the optimizer state")?)?;
    let info = SceneCheckpointInfo {
        format: CHECKPOINT_FORMAT,
        step: state.step,
        config: config.to_toml(),
        config_hash: config.hash_hex(),
        weights: weights.clone(),
        optimizer: optimizer.clone(),
        rng_state: state.rng.state(),
        lr_scale: state.lr_scale,
        model: state.model.config(),
        state_values: model_state.values,
        state_files,
        lr_horizon: Some(state.lr_horizon),
        train_seconds: Some(state.train_seconds),
        checksums,
        model_checksum: None,
    };
    let info = SceneCheckpointInfo { model_checksum: Some(shape_checksum(&info.model)), ..info };
    // Read the step files back before checkpoint.json names them (the previous checkpoint
    // stays the one on record until they are verified), then checkpoint.json itself.
    for name in info.files() {
        read_checked(&run.path, name, info.checksums.get(name))?;
    }
    run.write("checkpoint.json", serde_json::to_string_pretty(&info)?.as_bytes())?;
    let back = read_info(&run.path)?;
    if back.step != state.step || back.checksums != info.checksums {
        bail!(
            "{}: checkpoint.json reads back step {} after writing step {}",
            run.path.display(),
            back.step,
            state.step
        );
    }
    Ok(())
}

impl SceneCheckpointInfo {
    /// The step files the checkpoint names.
    pub fn files(&self) -> impl Iterator<Item = &String> {
        [&self.weights, &self.optimizer].into_iter().chain(self.state_files.values())
    }
}

/// Reads `checkpoint.json` of a scene run (a format-1 file is upgraded in memory).
pub fn read_info(run: &Path) -> Result<SceneCheckpointInfo> {
    let info_path = run.join("checkpoint.json");
    let text = std::fs::read_to_string(&info_path).with_context(|| format!("cannot read {}", info_path.display()))?;
    let value: serde_json::Value =
        serde_json::from_str(&text).with_context(|| format!("malformed {}", info_path.display()))?;
    if value.get("model").is_none() {
        return legacy_checkpoint::upgrade(value).with_context(|| format!("malformed {}", info_path.display()));
    }
    let info: SceneCheckpointInfo =
        serde_json::from_value(value).with_context(|| format!("malformed {}", info_path.display()))?;
    if info.format > CHECKPOINT_FORMAT {
        bail!(
            "{}: checkpoint format {} is newer than this nerf-cli reads ({CHECKPOINT_FORMAT})",
            info_path.display(),
            info.format
        );
    }
    Ok(info)
}

/// The model a checkpoint holds, on `device`: its shape from `info`, its weights and state
/// from the run's files.
fn load_model(run: &Path, info: &SceneCheckpointInfo, device: &Device) -> Result<SceneModel> {
    let at = run.join("checkpoint.json");
    if let Some(want) = &info.model_checksum
        && &shape_checksum(&info.model) != want
    {
        bail!(
            "{}: its model does not match the checksum it records for it: the file is damaged or edited",
            at.display()
        );
    }
    // Sizes that allocate without being parameters, then the parameters (f32) and their copy
    // while the weights load: bounded before anything is allocated.
    if let Err(e) = info.model.check_shape() {
        bail!("{}: its model's {e}: the file is damaged or edited", at.display());
    }
    let params = info.model.num_params();
    let bytes = params as f64 * 8.0;
    if let Some(free) = nerf_core::train::available_memory()
        && bytes > free
    {
        bail!(
            "{}: its model needs {} for {params} parameters, more than the {} available",
            at.display(),
            nerf_core::train::human_bytes(bytes),
            nerf_core::train::human_bytes(free)
        );
    }
    let read = |name: &str| read_checked(run, name, info.checksums.get(name));
    let mut model = info
        .model
        .init(device)
        .with_record_bytes(read(&info.weights)?)
        .with_context(|| format!("{}: the weights of checkpoint.json's model", info.weights))?;
    let mut state = ModelState { values: info.state_values.clone(), blobs: BTreeMap::new() };
    for (name, file) in &info.state_files {
        state.blobs.insert(name.clone(), read(file)?);
    }
    model.restore_state(&state).with_context(|| {
        let files: Vec<&str> = info.state_files.values().map(String::as_str).collect();
        format!("{}: the model state in checkpoint.json ({})", run.display(), files.join(", "))
    })?;
    Ok(model)
}

/// Reads only the model of a scene run's checkpoint (what eval and render need), on
/// `device` without autodiff.
pub fn load_scene_model(run: &Path, device: &Device) -> Result<(SceneModel, SceneCheckpointInfo)> {
    let info = read_info(run)?;
    let model = load_model(run, &info, device)?;
    Ok((model, info))
}

/// Reads a scene run's checkpoint into a training state on `device` (for `config`, which must
/// describe the same model).
pub fn load_scene_checkpoint(
    run: &Path,
    config: &RunConfig,
    device: &Device,
) -> Result<(TrainState, SceneCheckpointInfo)> {
    let info_path = run.join("checkpoint.json");
    let info = read_info(run)?;
    let model = load_model(run, &info, &device.clone().autodiff())?;
    let bytes = read_checked(run, &info.optimizer, info.checksums.get(&info.optimizer))?;
    let optim = optimizer(config)
        .from_bytes(Bytes::from_bytes_vec(bytes))
        .with_context(|| format!("{} is not an optimizer record", info.optimizer))?;
    if !info.lr_scale.is_finite() || info.lr_scale <= 0.0 {
        bail!("{}: lr_scale {} is invalid", info_path.display(), info.lr_scale);
    }
    let lr_horizon = info.lr_horizon.unwrap_or_else(|| config.train.lr_horizon());
    let rng = Rng::from_state(info.rng_state);
    let train_seconds = info.train_seconds.unwrap_or(0.0);
    if !train_seconds.is_finite() || train_seconds < 0.0 {
        bail!("{}: train_seconds {train_seconds} is invalid", info_path.display());
    }
    let (step, lr_scale) = (info.step, info.lr_scale);
    let state = TrainState { model, optim, rng, step, lr_scale, lr_horizon, train_seconds };
    Ok((state, info))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn step_files_are_recognised_by_their_pattern() {
        for name in ["model-0000500.bpk", "optimizer-0000001.bpk", "occupancy-1234567.bin"] {
            assert!(is_step_file(name), "{name}");
        }
        for name in ["model-500.bpk", "checkpoint.json", "model-0000500.png", "Model-0000500.bpk", "-0000500.bin"] {
            assert!(!is_step_file(name), "{name}");
        }
    }
}
