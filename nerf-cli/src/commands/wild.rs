//! `nerf-cli wild --data SCENE --out DIR [--config FILE] [--set KEY=VALUE]...`: writes a
//! "wild" copy of a Blender scene for NeRF in the Wild experiments: the training images get
//! the seeded per-image exposure, white balance, tone and occluders of `[data.wild]`
//! (documented in `nerf_data::wild`), val/test are copied byte for byte, and `wild.json`
//! records every change. The same transform runs in memory when a config sets
//! `[data.wild] enabled = true`, so a fit does not need the copy.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use nerf_core::config::{RunConfig, load_config};
use nerf_data::write_wild_blender;

/// Arguments of `wild`.
#[derive(Debug, clap::Args)]
pub struct WildArgs {
    /// The clean Blender scene folder (transforms_train.json, …).
    #[arg(long, value_name = "PATH")]
    pub data: PathBuf,
    /// The folder to write (must not exist, or be empty).
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// A config whose [data.wild] section gives the options (default: the defaults).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Override a key, e.g. --set data.wild.seed=3 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
}

pub(crate) fn wild_command(args: &WildArgs) -> Result<()> {
    let config = match &args.config {
        Some(path) => load_config(path, &args.sets)?.config,
        None if args.sets.is_empty() => RunConfig::default(),
        None => nerf_core::config::load_config_str("", "(defaults)", &args.sets)?.config,
    };
    if !args.data.join("transforms_train.json").is_file() {
        bail!("{} is not a Blender scene folder (no transforms_train.json)", args.data.display());
    }
    let options = config.data.wild.clone();
    let manifest = write_wild_blender(&args.data, &args.out, &options)
        .with_context(|| format!("cannot write {}", args.out.display()))?;
    let occluded = manifest.frames.iter().filter(|f| !f.occluders.is_empty()).count();
    println!(
        "wild: {} training images changed ({occluded} with occluders, seed {}) -> {} \
         (wild.json lists every change; val/test copied unchanged)",
        manifest.frames.len(),
        options.seed,
        args.out.display()
    );
    Ok(())
}
