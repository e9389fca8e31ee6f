//! The resume policy: what a `fit --resume` may change. Any key but `train.steps` and
//! `train.max_seconds` needs `--force`; a change of the model a config describes is refused
//! even then, since the checkpoint's weights belong to its own model.
//!
//! The model check compares the shape the checkpoint stores (`SceneMethod::shape` when it was
//! written) with the one the new config describes for the training split it will resume on
//! (`SceneModelConfig::from_run`), so that another scene (another number of training images,
//! whose latents are part of the shape) is refused too. A method whose shape changes while it
//! trains (a grid that grows) stores the grown shape, and its `MethodConfig::resume_shape`
//! takes the grown parts from the stored shape before the comparison (by default nothing is
//! taken: no method here grows yet); the model is rebuilt from the stored shape.

use std::path::Path;

use anyhow::{Context, Result, bail};
use nerf_core::config::{RunConfig, load_config, load_config_str};
use nerf_core::models::SceneModelConfig;
use nerf_core::train::TrainState;
use nerf_data::{SceneSplit, Split, load_split};

use crate::run::image_checkpoint::stored_config;
use crate::run::metrics_line::truncate_metrics;
use crate::run::scene_checkpoint::{SceneCheckpointInfo, read_info};
use crate::run::scene_data::check_scene_data;
use serde_json::Value;

/// Keys a resume may change without `--force`.
pub const RESUMABLE_KEYS: [&str; 2] = ["train.steps", "train.max_seconds"];

/// `key: a -> b` for each dotted key whose value differs between `a` and `b` (a key one side
/// lacks reads as `null`), in key order.
pub fn json_differences(prefix: &str, a: &Value, b: &Value) -> Vec<String> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter()
                .flat_map(|k| {
                    let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                    json_differences(&p, x.get(k).unwrap_or(&Value::Null), y.get(k).unwrap_or(&Value::Null))
                })
                .collect()
        }
        _ if a == b => Vec::new(),
        _ => vec![format!("{prefix}: {a} -> {b}")],
    }
}

/// Keys whose values differ between two configs, except those a resume may change.
pub fn config_differences(old: &RunConfig, new: &RunConfig) -> Vec<String> {
    let json = |c: &RunConfig| serde_json::to_value(c).unwrap_or_default();
    json_differences("", &json(old), &json(new))
        .into_iter()
        .filter(|d| !RESUMABLE_KEYS.iter().any(|k| d.starts_with(&format!("{k}: "))))
        .collect()
}

/// Refuses a resume of `run` whose `config.toml` was edited since its checkpoint (or written by
/// a resume that stopped before its first checkpoint) unless the resume's config `new` asks
/// for the same values: an edit is neither ignored nor applied unseen. `old`: the checkpoint's
/// config.
pub fn check_resume_edits(run: &Path, old: &RunConfig, new: &RunConfig) -> Result<()> {
    let on_disk = load_config(&run.join("config.toml"), &[])?.config;
    let edited = config_differences(old, &on_disk);
    if !edited.is_empty() && !config_differences(&on_disk, new).is_empty() {
        bail!(
            "{}: config.toml differs from the checkpoint's config in {} key(s): {}. A resume trains the checkpoint's \
             config with the --set given: pass the keys you want as --set KEY=VALUE (with --force), or restore \
             config.toml",
            run.display(),
            edited.len(),
            edited.join("; ")
        );
    }
    Ok(())
}

/// How the model `new` describes for `train` differs from `stored`, the checkpoint's (empty:
/// the checkpoint's model may be trained on under `new`).
pub fn shape_differences(stored: &SceneModelConfig, new: &RunConfig, train: &SceneSplit) -> Vec<String> {
    let json = |c: &SceneModelConfig| serde_json::to_value(c).unwrap_or_default();
    let described = SceneModelConfig::from_run(new, train).resume_shape(stored);
    json_differences("", &json(stored), &json(&described))
}

/// A resume's configs, checked ([`plan_resume`]).
#[derive(Debug)]
pub struct ResumePlan {
    /// The checkpoint's config (hash-verified).
    pub old: RunConfig,
    /// The checkpoint's config with the resume's `--set`s.
    pub new: RunConfig,
    /// What loading `new` warned of.
    pub warnings: Vec<String>,
    pub info: SceneCheckpointInfo,
    /// `new`'s training split.
    pub train: SceneSplit,
}

/// Refuses to resume an image fit (only scene runs keep what a resume needs).
pub fn resumable(config: &RunConfig, run: &Path) -> Result<()> {
    if !config.model.kind.is_scene() {
        bail!("--resume continues scene (NeRF) runs; {} is an image fit", run.display());
    }
    Ok(())
}

/// Reads and checks the resume of `run` with `sets`: the checkpoint's config (hash-verified),
/// edits of config.toml since, the keys that differ (refused without `force`), `check_memory`,
/// the data the run was trained on, and the model's shape (refused even with `force`).
pub fn plan_resume(
    run: &Path,
    sets: &[String],
    force: bool,
    check_memory: &dyn Fn(&RunConfig) -> Result<()>,
) -> Result<ResumePlan> {
    // The checkpoint carries the config it was trained with; config.toml may already show a
    // later (possibly interrupted) resume's settings.
    let info = read_info(run).with_context(|| format!("{} has no scene checkpoint to resume", run.display()))?;
    let old = stored_config(run, &info.config, &info.config_hash)?;
    let origin = format!("{} (checkpoint config)", run.join("checkpoint.json").display());
    let loaded = load_config_str(&info.config, &origin, sets)?;
    let new = loaded.config;
    resumable(&new, run)?;
    check_resume_edits(run, &old, &new)?;
    let diffs = config_differences(&old, &new);
    if !diffs.is_empty() && !force {
        bail!(
            "the config differs from the checkpoint's in {} key(s): {}; pass --force to resume anyway",
            diffs.len(),
            diffs.join("; ")
        );
    }
    check_memory(&new)?;
    check_scene_data(run, &new)?;
    let train = load_split(&new.data, Split::Train)?;
    // Keys that change the model's shape or kind cannot be forced: the checkpoint's weights
    // belong to its own model, and training them under another config would be a lie.
    let changed = shape_differences(&info.model, &new, &train);
    if !changed.is_empty() {
        bail!(
            "the new config changes the model the checkpoint holds ({}), which no resume can do, even with --force; \
             start a new run with --config instead",
            changed.join("; ")
        );
    }
    Ok(ResumePlan { old, new, warnings: loaded.warnings, info, train })
}

/// Readies the loaded `state` of `run` to go on under `new`: refuses a run already at
/// `train.steps`, unless its final validation and summary are missing (then the fit trains no
/// step and finishes them); keeps a set `train.lr_decay_steps`; drops metrics lines past the
/// checkpoint. Returns what to tell the user.
pub fn ready_state(run: &Path, new: &RunConfig, state: &mut TrainState) -> Result<Vec<String>> {
    let mut notes = Vec::new();
    let unfinished = state.step >= new.train.steps && !run.join("summary.json").exists();
    if unfinished {
        notes.push(format!(
            "{}: all {} steps are done but the final validation and summary.json are missing: finishing them",
            run.display(),
            state.step
        ));
    } else if state.step >= new.train.steps {
        bail!(
            "{} is already at step {} of train.steps = {}; extend it with --set train.steps=N (N > {})",
            run.display(),
            state.step,
            new.train.steps,
            state.step
        );
    }
    if new.train.lr_decay_steps > 0 {
        state.lr_horizon = new.train.lr_decay_steps;
    }
    let dropped = truncate_metrics(run, state.step)?;
    if dropped > 0 {
        notes.push(format!(
            "{}: dropped {dropped} line(s) of metrics.jsonl past the checkpoint's step {}",
            run.display(),
            state.step
        ));
    }
    Ok(notes)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn differences_name_each_changed_key_and_skip_the_resumable_ones() {
        let old = RunConfig::default();
        let mut new = old.clone();
        assert!(config_differences(&old, &new).is_empty());
        new.train.steps += 100;
        new.train.max_seconds = 60.0;
        assert!(config_differences(&old, &new).is_empty(), "steps and the time budget may change");
        new.train.lr = 1e-2;
        new.seed = 7;
        let was = serde_json::json!(old.train.lr);
        assert_eq!(config_differences(&old, &new), ["seed: 0 -> 7".to_owned(), format!("train.lr: {was} -> 0.01")]);
        let a = serde_json::json!({ "x": { "y": 1, "z": [1, 2] } });
        let b = serde_json::json!({ "x": { "y": 2, "w": true, "z": [1, 2] } });
        assert_eq!(json_differences("", &a, &b), ["x.w: null -> true", "x.y: 1 -> 2"]);
    }
}
