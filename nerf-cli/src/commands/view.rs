//! `nerf-cli view --run RUN_DIR [--port N] [--host H] [--backend B]`: serves the viewer's page
//! for a trained scene run (see [`nerf_run::view`]) until stopped. The weights are read from the
//! run's checkpoint, and read again when it changes, so a run that another process is training
//! (or resuming) is followed as its checkpoints land.

use std::path::PathBuf;
use std::sync::Arc;

use anyhow::Result;
use nerf_data::{Split, load_split, load_val_split};
use nerf_run::run::open::scene_run_config;
use nerf_run::run::scene_checkpoint::load_scene_model;
use nerf_run::view::server::{Reloader, WeightSource};
use nerf_run::view::{ModelSlot, ViewScene, Viewer, ViewerOptions};

use crate::args::BackendArg;
use crate::backend;

/// Arguments of `view`.
#[derive(Debug, clap::Args)]
pub struct ViewArgs {
    /// The run directory (config.toml + checkpoint) of a scene fit.
    #[arg(long, value_name = "RUN_DIR")]
    pub run: PathBuf,
    /// The port (default 7007, or a free one when 7007 is taken; 0: any free port).
    #[arg(long)]
    pub port: Option<u16>,
    /// The address to listen on. The default is reachable from this machine only; another
    /// (for example 0.0.0.0) shows the run to anyone who can reach this machine.
    #[arg(long, default_value = "127.0.0.1")]
    pub host: String,
    /// Render on this backend instead of the run's own.
    #[arg(long, value_enum)]
    pub backend: Option<BackendArg>,
}

pub(crate) fn view_command(args: &ViewArgs) -> Result<()> {
    let config = scene_run_config(&args.run, None, "view")?;
    let device = backend::usable_device(args.backend.map_or(config.backend, Into::into))?;
    // Fail now on a missing or broken checkpoint rather than on the first frame; the weights read
    // here are the first ones served (the time is taken first, so a checkpoint that lands
    // while they are read is read again).
    let read_at = std::fs::metadata(args.run.join("checkpoint.json")).and_then(|m| m.modified()).ok();
    let (model, info) = load_scene_model(&args.run, &device)?;
    let slot = Arc::new(ModelSlot::default());
    slot.set(info.step, model);
    let train = load_split(&config.data, Split::Train)?;
    let val = load_val_split(&config.data)?;
    let scene = ViewScene::new(args.run.clone(), &config, &train, val.as_ref(), device.clone());
    drop((train, val));
    let run = args.run.clone();
    let reload: Reloader = Box::new(move || {
        let (model, info) = load_scene_model(&run, &device)?;
        Ok((info.step, model))
    });
    let options = ViewerOptions { host: args.host.clone(), port: args.port };
    if let Some(warning) = options.exposure_warning() {
        eprintln!("{warning}");
    }
    let viewer = Viewer::start(scene, slot, WeightSource::Checkpoint { reload, read_at }, &options)?;
    println!("view: {} (step {}) at {}  (Ctrl-C to stop)", args.run.display(), info.step, viewer.url());
    viewer.wait();
    Ok(())
}
