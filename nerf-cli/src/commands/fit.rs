//! `nerf-cli fit --config FILE [--out RUN_DIR] [--set KEY=VALUE]...` and
//! `nerf-cli fit --resume RUN_DIR [--set train.steps=N] [--force]`.

use std::ops::ControlFlow;
use std::path::Path;
use std::sync::Arc;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use nerf_core::config::{LoadedConfig, RunConfig, load_config};
use nerf_core::models::SceneModelConfig;
use nerf_core::train::memory::PER_PARAMETER;
use nerf_core::train::{
    FitError, ImageEvent, ImageFit, MemoryEstimate, SceneEvent, TrainState, available_memory, data_memory, fit_image,
    fit_scene, human_bytes, training_memory,
};
use nerf_data::{SceneSplit, Split, load_split, load_val_split};
use nerf_run::run::image_checkpoint::write_checkpoint;
use nerf_run::run::image_target::load_image;
use nerf_run::run::lock::RunLock;
use nerf_run::run::metrics_line::{MetricsLine, truncate_metrics};
use nerf_run::run::pose_report::{POSES_FILE, pose_report};
use nerf_run::run::resume::{plan_resume, ready_state, resumable};
use nerf_run::run::run_dir::RunDir;
use nerf_run::run::scene_checkpoint::{load_scene_checkpoint, read_info, write_scene_checkpoint};
use nerf_run::run::scene_data::{DATA_FILE, check_scene_data, record_scene_data};
use nerf_run::run::summary::Summary;
use nerf_run::view::server::WeightSource;
use nerf_run::view::{ModelSlot, ViewScene, Viewer, ViewerOptions};

use crate::backend;
use crate::cli::FitArgs;
use crate::interrupt::InterruptGuard;
use crate::progress::Progress;

/// A finished fit: the run directory and its summary.
#[derive(Debug)]
pub struct FitOutcome {
    pub run_dir: std::path::PathBuf,
    pub summary: Summary,
    /// The viewer of `fit --view`, still serving the final weights.
    pub viewer: Option<Viewer>,
}

/// The memory a fit may use: `--max-memory`, or what the machine has available.
#[derive(Debug, Clone)]
pub struct MemoryLimit {
    pub bytes: Option<f64>,
    pub source: String,
}

impl MemoryLimit {
    /// `--max-memory` if given, else the machine's available memory (no limit where the OS
    /// does not say).
    pub fn new(max_memory: Option<crate::args::MemorySize>) -> Self {
        match max_memory {
            Some(m) => Self { bytes: Some(m.0), source: "--max-memory".into() },
            None => Self { bytes: available_memory(), source: "this machine's available memory".into() },
        }
    }

    /// Refuses `estimate` past the limit, naming its largest part and the keys that set it.
    fn check(&self, estimate: &MemoryEstimate) -> Result<()> {
        match self.bytes {
            Some(limit) => estimate.check(limit, &self.source).map_err(anyhow::Error::msg),
            None => Ok(()),
        }
    }
}

pub(crate) fn fit_command(args: &FitArgs) -> Result<()> {
    let limit = MemoryLimit::new(args.max_memory);
    let view = args.view.then(|| ViewerOptions {
        host: args.view_host.clone().unwrap_or_else(|| ViewerOptions::default().host),
        port: args.view_port,
    });
    if let Some(warning) = view.as_ref().and_then(ViewerOptions::exposure_warning) {
        eprintln!("{warning}");
    }
    let view = view.as_ref();
    let outcome = match (&args.config, &args.resume) {
        (_, Some(run)) => resume(run, &args.sets, args.force, args.quiet, &limit, view)?,
        (Some(config), None) => {
            let loaded = load_config(config, &args.sets)?;
            for w in &loaded.warnings {
                eprintln!("warning: {w}");
            }
            let stem = config.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
            run_fit(&loaded, args.out.as_deref(), &stem, args.quiet, &limit, view)?
        }
        (None, None) => bail!("fit needs --config FILE or --resume RUN_DIR"),
    };
    let s = &outcome.summary;
    let ssim = s.final_ssim.map(|v| format!(", SSIM {v:.4}")).unwrap_or_default();
    let rate = match s.rays_per_s {
        Some(r) => format!("{r:.0} rays/s"),
        None => format!("{:.0} samples/s", s.samples_per_s),
    };
    let baseline = s.baseline_psnr.map(|b| format!(" (a constant image: {b:.2})")).unwrap_or_default();
    println!(
        "fit: {} steps in {:.1} s on {} ({rate}), PSNR {:.2} dB{baseline}{ssim}, {} params -> {}",
        s.steps,
        s.train_seconds,
        s.backend,
        s.final_psnr,
        s.params,
        outcome.run_dir.display()
    );
    match outcome.viewer {
        Some(v) if args.view_exit => v.stop(),
        Some(v) => {
            eprintln!("viewer: training done; serving the final weights at {} (Ctrl-C to stop)", v.url());
            v.wait();
        }
        None => {}
    }
    Ok(())
}

/// Runs a fit for a loaded config, writing the run directory (`out`, or `runs/<stem>`).
pub fn run_fit(
    loaded: &LoadedConfig,
    out: Option<&Path>,
    stem: &str,
    quiet: bool,
    limit: &MemoryLimit,
    view: Option<&ViewerOptions>,
) -> Result<FitOutcome> {
    let config = &loaded.config;
    limit.check(&data_memory(config))?;
    if config.model.kind.is_scene() {
        let train = load_split(&config.data, Split::Train)?;
        return run_scene_fit(config, train, RunPlace::New { out, stem }, None, quiet, limit, view);
    }
    if view.is_some() {
        bail!("--view shows scene (NeRF, NGP, MPI) fits; an image fit's result is its render.png");
    }
    let target = load_image(config)?;
    limit.check(&training_memory(config, None, target.len()))?;
    let device = backend::usable_device(config.backend)?;

    let mut run = RunDir::create(out, stem)?;
    run.write("config.toml", loaded.to_toml().as_bytes())?;
    record_scene_data(&run.path, config)?;
    target.save_png(&run.file("target.png"))?;

    let progress = Progress::new(config.train.steps, quiet, "pixels");
    let mut failure: Option<anyhow::Error> = None;
    // A failed write stops training at once (the last checkpoint on disk stays intact).
    let fit: Result<ImageFit, _> = fit_image(config, &target, &device, &mut |event| {
        let written = match event {
            ImageEvent::Step(r) => {
                progress.update(&r);
                run.log_metrics(&MetricsLine::from_report(&r, false))
            }
            ImageEvent::Checkpoint { step, model } => {
                write_checkpoint(&run, step, config, model).with_context(|| format!("checkpoint at step {step}"))
            }
            ImageEvent::Rollback { at_step, to_step, lr_scale, reason } => {
                progress.println(&rollback_warning(&reason, at_step, to_step, lr_scale));
                Ok(())
            }
        };
        stop_on_error(written, &mut failure)
    });
    progress.finish();
    if let Some(e) = failure {
        return Err(e.context(format!("training stopped; {}", image_checkpoint_state(&run))));
    }
    record_divergence(&run, &fit)?;
    let fit = fit.with_context(|| {
        if run.file("checkpoint.json").is_file() {
            format!("run directory {} keeps its last checkpoint", run.path.display())
        } else {
            format!("run directory {} has no checkpoint: none was due before this", run.path.display())
        }
    })?;
    fit.render.save_png(&run.file("render.png"))?;
    let summary = Summary {
        steps: fit.steps,
        train_seconds: fit.train_seconds,
        eval_seconds: fit.eval_seconds,
        final_psnr: fit.final_psnr,
        train_psnr: Some(fit.train_psnr),
        train_pixels: fit.train_pixels,
        val_pixels: fit.val_pixels,
        final_ssim: fit.final_ssim,
        baseline_psnr: Some(fit.baseline_psnr),
        params: fit.params,
        samples_per_s: fit.samples_per_s,
        stopped_by: fit.stop.to_string(),
        rollbacks: fit.rollbacks,
        width: target.width,
        height: target.height,
        ..Summary::for_run(config)
    };
    run.write("summary.json", serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(FitOutcome { run_dir: run.path.clone(), summary, viewer: None })
}

/// A run stopped by the divergence guard leaves `divergence.json` (`step`, `reason`, `lr`) in
/// its directory beside the error, so that sweeps and scripts tell it from a crash (a resumed
/// run that then finishes removes it).
fn record_divergence<T>(run: &RunDir, fit: &Result<T, FitError>) -> Result<()> {
    let path = run.file("divergence.json");
    match fit {
        Err(FitError::Diverged { step, reason, lr }) => {
            let record = serde_json::json!({ "step": step, "reason": reason, "lr": lr });
            run.write("divergence.json", serde_json::to_string_pretty(&record)?.as_bytes())?;
        }
        Ok(_) if path.exists() => {
            std::fs::remove_file(&path).with_context(|| format!("cannot remove {}", path.display()))?
        }
        _ => {}
    }
    Ok(())
}

/// The warning a divergence-guard rollback prints.
fn rollback_warning(reason: &str, at_step: usize, to_step: usize, lr_scale: f64) -> String {
    format!(
        "warning: {reason} at step {at_step}; rolled back to step {to_step} with the learning rate scaled by {lr_scale}"
    )
}

/// Keeps the first error and stops the trainer on it.
fn stop_on_error(result: Result<()>, failure: &mut Option<anyhow::Error>) -> ControlFlow<()> {
    match result {
        Ok(()) => ControlFlow::Continue(()),
        Err(e) => {
            failure.get_or_insert(e);
            ControlFlow::Break(())
        }
    }
}

/// What an image run directory keeps, for error messages.
fn image_checkpoint_state(run: &RunDir) -> String {
    if run.file("checkpoint.json").is_file() {
        format!("run directory {} keeps its last checkpoint", run.path.display())
    } else {
        format!("run directory {} has no checkpoint", run.path.display())
    }
}

/// Where a scene fit writes its run: a new run directory (under `out`, named from `stem`) or
/// the existing one it resumes.
enum RunPlace<'a> {
    New { out: Option<&'a Path>, stem: &'a str },
    Existing(&'a Path),
}

fn run_scene_fit(
    config: &RunConfig,
    train: SceneSplit,
    place: RunPlace<'_>,
    resume: Option<TrainState>,
    quiet: bool,
    limit: &MemoryLimit,
    view: Option<&ViewerOptions>,
) -> Result<FitOutcome> {
    limit.check(&training_memory(config, Some(&train), 0))?;
    let val = load_val_split(&config.data)?;
    for w in train.warnings.iter() {
        eprintln!("warning: {w}");
    }
    let device = backend::usable_device(config.backend)?;
    let mut run = match place {
        RunPlace::New { out, stem } => RunDir::create(out, stem)?,
        RunPlace::Existing(path) => RunDir::open_existing(path)?,
    };
    run.write("config.toml", config.to_toml().as_bytes())?;
    // What data.path names: checked by every command that reads the run (a resume included,
    // before it gets here; a run from before data.json gets one now).
    if !run.path.join(DATA_FILE).exists() {
        record_scene_data(&run.path, config)?;
    }
    let shape = SceneModelConfig::from_run(config, &train);
    let params = shape.num_params();
    if !quiet {
        eprintln!(
            "{} train frames ({} rays, {}), {} params ({} with their gradients and Adam's moments)",
            train.frames.len(),
            train.num_rays(),
            human_bytes(train.memory_bytes() as f64),
            params,
            human_bytes(params as f64 * PER_PARAMETER)
        );
        if config.data.wild.enabled {
            let w = &config.data.wild;
            eprintln!(
                "data.wild: the {} training images are changed (seed {}, exposure ±{} stops, occluders in ~{:.0} %); \
                 val/test are not",
                train.frames.len(),
                w.seed,
                w.exposure_stops,
                100.0 * w.occluded_fraction
            );
        }
        if let Some(line) = shape.describe() {
            eprintln!("{line}");
        }
    }
    let viewer = match view {
        Some(options) => {
            let scene = ViewScene::new(run.path.clone(), config, &train, val.as_ref(), device.clone());
            let v = Viewer::start(scene, Arc::new(ModelSlot::default()), WeightSource::Live, options)?;
            eprintln!("viewer: {} (live while training)", v.url());
            Some(v)
        }
        None => None,
    };
    let progress = Progress::new(config.train.steps, quiet, "rays");
    let mut failure: Option<anyhow::Error> = None;
    // A failed write stops training at once (the last checkpoint on disk stays intact); Ctrl-C
    // stops it after the step under way, with a checkpoint of it.
    let interrupt = InterruptGuard::install();
    let fit = fit_scene(config, &train, val.as_ref(), &device, resume, &mut |event| {
        let written = match event {
            SceneEvent::Step(r) => {
                progress.update(&r);
                run.log_metrics(&MetricsLine::from_report(&r, true))
            }
            SceneEvent::Weights { step, model } => {
                if let Some(v) = &viewer {
                    v.slot().offer(step, model);
                }
                Ok(())
            }
            SceneEvent::Checkpoint(state) => write_scene_checkpoint(&run, config, state)
                .with_context(|| format!("checkpoint at step {}", state.step)),
            SceneEvent::Rollback { at_step, to_step, lr_scale, reason } => {
                progress.println(&rollback_warning(&reason, at_step, to_step, lr_scale));
                Ok(())
            }
        };
        stop_on_error(written, &mut failure)
    });
    drop(interrupt);
    progress.finish();
    let state = || match read_info(&run.path) {
        Ok(info) => format!("run directory {} keeps its last good checkpoint (step {})", run.path.display(), info.step),
        Err(_) => format!(
            "run directory {} has no checkpoint: none was due before this (train.checkpoint_every = {})",
            run.path.display(),
            config.train.checkpoint_every
        ),
    };
    if let Some(e) = failure {
        return Err(e.context(format!("training stopped; {}", state())));
    }
    record_divergence(&run, &fit)?;
    let fit = fit.with_context(state)?;
    let summary = Summary::for_scene_fit(config, &fit, &train, val.as_ref());
    if let (Some(n), false) = (&summary.ngp, quiet) {
        eprintln!("{}", n.report_line());
    }
    if let Some((s, entries)) = pose_report(&fit.state.model, &train) {
        run.write(POSES_FILE, serde_json::to_string_pretty(&entries)?.as_bytes())?;
        if !quiet {
            eprintln!("{}", s.report_line());
        }
    }
    run.write("summary.json", serde_json::to_string_pretty(&summary)?.as_bytes())?;
    if let Some(v) = &viewer {
        v.slot().set(fit.state.step, fit.state.model.valid());
    }
    Ok(FitOutcome { run_dir: run.path.clone(), summary, viewer })
}

fn resume(
    run: &Path,
    sets: &[String],
    force: bool,
    quiet: bool,
    limit: &MemoryLimit,
    view: Option<&ViewerOptions>,
) -> Result<FitOutcome> {
    // A run killed before its first checkpoint holds its config and no weights: it starts
    // again from step 0 (nothing of it is lost: it trained nothing that was kept).
    if !run.join("checkpoint.json").exists() && run.join("config.toml").is_file() {
        return restart(run, sets, quiet, limit, view);
    }
    // Held until the resumed fit ends: a second writer would interleave metrics.jsonl.
    let _lock = RunLock::acquire(run)?;
    let plan = plan_resume(run, sets, force, &|c| limit.check(&data_memory(c)))?;
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let device = backend::usable_device(plan.new.backend)?;
    let (mut state, _) = load_scene_checkpoint(run, &plan.old, &device)?;
    for note in ready_state(run, &plan.new, &mut state)? {
        eprintln!("{note}");
    }
    let (new, train) = (plan.new, plan.train);
    run_scene_fit(&new, train, RunPlace::Existing(run), Some(state), quiet, limit, view)
}

/// `fit --resume` of a run with no checkpoint yet: its `config.toml` (with `sets`) from step 0.
fn restart(
    run: &Path,
    sets: &[String],
    quiet: bool,
    limit: &MemoryLimit,
    view: Option<&ViewerOptions>,
) -> Result<FitOutcome> {
    let _lock = RunLock::acquire(run)?;
    let loaded = load_config(&run.join("config.toml"), sets)?;
    for w in &loaded.warnings {
        eprintln!("warning: {w}");
    }
    let config = loaded.config;
    resumable(&config, run)?;
    eprintln!(
        "{}: no checkpoint yet (the fit stopped before its first): starting it again from step 0 with its config.toml",
        run.display()
    );
    limit.check(&data_memory(&config))?;
    check_scene_data(run, &config)?;
    let train = load_split(&config.data, Split::Train)?;
    truncate_metrics(run, 0)?;
    run_scene_fit(&config, train, RunPlace::Existing(run), None, quiet, limit, view)
}
