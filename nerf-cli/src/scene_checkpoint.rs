//! Scene-fit checkpoints, written so that a crash at any moment leaves a loadable one:
//! `model-<step>.bpk` and `optimizer-<step>.bpk` are written (atomically) first, then
//! `checkpoint.json` (atomically) names them with the step, the RNG state, the learning-rate
//! scale and the config hash; older step files are removed only after that.

use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use burn::prelude::*;
use burn::store::ModuleRecord;
use burn::tensor::Bytes;
use nerf_core::config::RunConfig;
use nerf_core::{MpiModelConfig, NerfModelConfig, NgpModelConfig, Rng, SceneModel, SceneModelConfig, TrainState, optimizer};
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
    /// NGP runs: the model with its `"auto"` sizes resolved (eval and render rebuild it from
    /// this, without the scene).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ngp: Option<NgpModelConfig>,
    /// MPI runs: the planes and reference camera, `"auto"` resolved.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mpi: Option<MpiModelConfig>,
    /// NGP runs: the occupancy grid's densities (`occupancy-<step>.bin`, f32 little-endian)
    /// and its update count.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub occupancy: Option<String>,
    #[serde(default)]
    pub occupancy_updates: usize,
    /// NGP: `TrainState::culled` (early termination's last measured gain).
    #[serde(default = "one")]
    pub culled: f64,
}

fn one() -> f64 {
    1.0
}

fn model_bytes(model: &SceneModel) -> Result<Vec<u8>> {
    let bytes = match model {
        SceneModel::Nerf(m) => m.clone().into_record().into_bytes(),
        SceneModel::Ngp(m) => m.clone().into_record().into_bytes(),
        SceneModel::Mpi(m) => m.clone().into_record().into_bytes(),
    };
    Ok(bytes.context("cannot serialise the model")?.to_vec())
}

/// Writes `state` as the run's checkpoint.
pub fn write_scene_checkpoint(run: &RunDir, config: &RunConfig, state: &TrainState) -> Result<()> {
    let weights = format!("model-{:07}.bpk", state.step);
    let optimizer = format!("optimizer-{:07}.bpk", state.step);
    run.write(&weights, &model_bytes(&state.model)?)?;
    let occupancy = match &state.model {
        SceneModel::Ngp(m) => {
            let name = format!("occupancy-{:07}.bin", state.step);
            run.write(&name, &m.grid.density_bytes())?;
            Some((name, m.grid.updates))
        }
        SceneModel::Nerf(_) | SceneModel::Mpi(_) => None,
    };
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
        ngp: state.model.ngp().map(|m| m.config.clone()),
        mpi: state.model.mpi().map(|m| m.config.clone()),
        occupancy_updates: occupancy.as_ref().map_or(0, |o| o.1),
        occupancy: occupancy.map(|o| o.0),
        culled: state.culled,
    };
    run.write("checkpoint.json", serde_json::to_string_pretty(&info)?.as_bytes())?;
    for entry in std::fs::read_dir(&run.path).with_context(|| format!("cannot list {}", run.path.display()))? {
        let name = entry?.file_name().to_string_lossy().into_owned();
        let old = ((name.starts_with("model-") || name.starts_with("optimizer-")) && name.ends_with(".bpk"))
            || (name.starts_with("occupancy-") && name.ends_with(".bin"));
        if old && name != weights && name != optimizer && Some(&name) != info.occupancy.as_ref() {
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

/// The model a checkpoint holds, on `device`: its shape from `info` (NGP, MPI) or `config` (NeRF),
/// its weights (and occupancy grid) from the run's files.
fn load_model(run: &Path, info: &SceneCheckpointInfo, config: &RunConfig, device: &Device) -> Result<SceneModel> {
    let read = |name: &str| -> Result<Vec<u8>> {
        let p = run.join(name);
        std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))
    };
    let record = ModuleRecord::from_bytes(Bytes::from_bytes_vec(read(&info.weights)?))
        .with_context(|| format!("{} is not a burnpack record", info.weights))?;
    let misfit = || format!("{} does not fit the model of config.toml", info.weights);
    if let Some(shape) = &info.mpi {
        let model = SceneModelConfig::Mpi(shape.clone()).init(device);
        let SceneModel::Mpi(m) = model else { unreachable!("an MPI shape builds an MPI model") };
        return Ok(SceneModel::Mpi(m.try_load_record(record).with_context(misfit)?));
    }
    match &info.ngp {
        None => {
            let model = NerfModelConfig::from_run(config).init(device).try_load_record(record).with_context(misfit)?;
            Ok(SceneModel::Nerf(model))
        }
        Some(shape) => {
            let mut model = SceneModelConfig::Ngp(shape.clone(), None).init(device);
            let SceneModel::Ngp(m) = &mut model else { unreachable!("an NGP shape builds an NGP model") };
            let loaded = m.clone().try_load_record(record).with_context(misfit)?;
            *m = loaded;
            let name = info.occupancy.as_deref().with_context(|| format!("{}: an NGP checkpoint without its occupancy grid", run.display()))?;
            m.grid
                .restore(&read(name)?, info.occupancy_updates)
                .with_context(|| format!("{name} does not hold a {}³ occupancy grid", m.grid.resolution))?;
            Ok(model)
        }
    }
}

/// Reads only the model of a scene run's checkpoint (what eval and render need), on
/// `device` without autodiff.
pub fn load_scene_model(run: &Path, config: &RunConfig, device: &Device) -> Result<(SceneModel, SceneCheckpointInfo)> {
    let info = read_info(run)?;
    let model = load_model(run, &info, config, device)?;
    Ok((model, info))
}

/// Reads a scene run's checkpoint into a training state on `device` (for `config`, which must
/// describe the same model).
pub fn load_scene_checkpoint(run: &Path, config: &RunConfig, device: &Device) -> Result<(TrainState, SceneCheckpointInfo)> {
    let info_path = run.join("checkpoint.json");
    let info = read_info(run)?;
    let model = load_model(run, &info, config, &device.clone().autodiff())?;
    let p = run.join(&info.optimizer);
    let bytes = std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))?;
    let optim = optimizer(config)
        .from_bytes(Bytes::from_bytes_vec(bytes))
        .with_context(|| format!("{} is not an optimizer record", info.optimizer))?;
    if !info.lr_scale.is_finite() || info.lr_scale <= 0.0 {
        bail!("{}: lr_scale {} is invalid", info_path.display(), info.lr_scale);
    }
    let state =
        TrainState { model, optim, rng: Rng::from_state(info.rng_state), step: info.step, lr_scale: info.lr_scale, culled: info.culled };
    Ok((state, info))
}
