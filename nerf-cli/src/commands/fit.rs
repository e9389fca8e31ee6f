//! `nerf-cli fit --config FILE [--out RUN_DIR] [--set KEY=VALUE]...` and
//! `nerf-cli fit --resume RUN_DIR [--set train.steps=N] [--force]`.

use std::path::Path;

use anyhow::{Context, Result, bail};
use burn::module::Module;
use nerf_core::config::{DataKind, LoadedConfig, ModelKind, RunConfig, load_config};
use nerf_core::scene_source::{load_scene_split, load_val_split};
use nerf_core::{FitEvent, ImageFit, SceneEvent, SceneModelConfig, StepReport, StopReason, TrainState, fit_image, fit_scene};
use nerf_data::{ImageData, Split, procedural_image};
use serde_json::json;

use crate::progress::Progress;
use crate::scene_checkpoint::{load_scene_checkpoint, write_scene_checkpoint};
use crate::summary::NgpSummary;
use crate::{FitArgs, RunDir, Summary, backend, write_checkpoint};

/// A finished fit: the run directory and its summary.
#[derive(Debug)]
pub struct FitOutcome {
    pub run_dir: std::path::PathBuf,
    pub summary: Summary,
}

pub(crate) fn fit_command(args: &FitArgs) -> Result<()> {
    let outcome = match (&args.config, &args.resume) {
        (_, Some(run)) => resume(run, &args.sets, args.force, args.quiet)?,
        (Some(config), None) => {
            let loaded = load_config(config, &args.sets)?;
            let stem = config.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
            run_fit(&loaded, args.out.as_deref(), &stem, args.quiet)?
        }
        (None, None) => bail!("fit needs --config FILE or --resume RUN_DIR"),
    };
    let s = &outcome.summary;
    let ssim = s.final_ssim.map(|v| format!(", SSIM {v:.4}")).unwrap_or_default();
    let rate = match s.rays_per_s {
        Some(r) => format!("{r:.0} rays/s"),
        None => format!("{:.0} samples/s", s.samples_per_s),
    };
    println!(
        "fit: {} steps in {:.1} s on {} ({rate}), PSNR {:.2} dB{ssim}, {} params -> {}",
        s.steps,
        s.train_seconds,
        s.backend,
        s.final_psnr,
        s.params,
        outcome.run_dir.display()
    );
    Ok(())
}

/// The target of an image fit: `data.path`, or the embedded procedural image.
pub(crate) fn load_image(config: &RunConfig) -> Result<ImageData> {
    if config.data.path.is_empty() {
        return Ok(procedural_image(config.data.image_size));
    }
    Ok(ImageData::load(Path::new(&config.data.path))?)
}

pub(crate) fn metrics_line(r: &StepReport, rays: bool) -> serde_json::Value {
    let mut line = json!({
        "step": r.step, "elapsed_s": r.elapsed_s, "loss": r.loss, "psnr": r.psnr, "lr": r.lr,
    });
    line[if rays { "rays_per_s" } else { "samples_per_s" }] = json!(r.samples_per_s);
    if let Some(v) = r.val_psnr {
        line["val_psnr"] = json!(v);
    }
    if let Some(v) = r.val_ssim {
        line["val_ssim"] = json!(v);
    }
    line
}

fn check_pairing(loaded: &LoadedConfig) -> Result<()> {
    let c = &loaded.config;
    match (c.data.kind, c.model.kind) {
        (DataKind::Image, ModelKind::Mlp) => Ok(()),
        (DataKind::Image, kind) => bail!(
            "model.kind = \"{}\" ({}) needs a posed scene, but data.kind = \"image\"",
            kind.name(),
            loaded.origin("model.kind")
        ),
        (kind, ModelKind::Mlp) => bail!(
            "data.kind = \"{}\" is a posed scene: set model.kind = \"nerf\" ({} sets \"mlp\")",
            kind.name(),
            loaded.origin("model.kind")
        ),
        (_, ModelKind::Nerf | ModelKind::Ngp | ModelKind::Mpi) => Ok(()),
    }
}

/// Runs a fit for a loaded config, writing the run directory (`out`, or `runs/<stem>`).
pub fn run_fit(loaded: &LoadedConfig, out: Option<&Path>, stem: &str, quiet: bool) -> Result<FitOutcome> {
    check_pairing(loaded)?;
    if loaded.config.model.kind.is_scene() {
        return run_scene_fit(&loaded.config, Target::New { out, stem }, None, quiet);
    }
    let config = &loaded.config;
    let target = load_image(config)?;
    let device = backend::usable_device(config.backend)?;

    let mut run = RunDir::create(out, stem)?;
    run.write("config.toml", loaded.to_toml().as_bytes())?;
    target.save_png(&run.file("target.png"))?;

    let progress = Progress::new(config.train.steps, quiet, "pixels");
    let mut failure: Option<anyhow::Error> = None;
    let fit: Result<ImageFit, _> = fit_image(config, &target, &device, &mut |event| match event {
        FitEvent::Step(r) => {
            progress.update(&r);
            if let Err(e) = run.log_metrics(&metrics_line(&r, false)) {
                failure.get_or_insert(e);
            }
        }
        FitEvent::Checkpoint { step, model } => {
            if let Err(e) = write_checkpoint(&run, step, config, model) {
                failure.get_or_insert(e);
            }
        }
    });
    progress.finish();
    let fit = fit.with_context(|| format!("run directory {} keeps the last checkpoint", run.path.display()))?;
    if let Some(e) = failure {
        return Err(e);
    }
    fit.render.save_png(&run.file("render.png"))?;
    let summary = Summary {
        backend: config.backend.name().into(),
        steps: fit.steps,
        train_seconds: fit.train_seconds,
        eval_seconds: fit.eval_seconds,
        final_psnr: fit.final_psnr,
        train_psnr: Some(fit.train_psnr),
        train_pixels: fit.train_pixels,
        val_pixels: fit.val_pixels,
        final_ssim: fit.final_ssim,
        params: fit.params,
        samples_per_s: fit.samples_per_s,
        rays_per_s: None,
        stopped_by: stop_name(fit.stop),
        data_kind: config.data.kind.name().into(),
        data_path: if config.data.path.is_empty() { "(embedded procedural image)".into() } else { config.data.path.clone() },
        width: target.width,
        height: target.height,
        peak_rss_mib: crate::peak_memory::peak_rss_mib(),
        config_hash: config.hash_hex(),
        nerf_cli_version: env!("CARGO_PKG_VERSION").into(),
        ngp: None,
    };
    run.write("summary.json", serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(FitOutcome { run_dir: run.path.clone(), summary })
}

fn stop_name(s: StopReason) -> String {
    match s {
        StopReason::Steps => "steps".into(),
        StopReason::MaxSeconds => "max_seconds".into(),
    }
}

enum Target<'a> {
    New { out: Option<&'a Path>, stem: &'a str },
    Existing(&'a Path),
}

fn run_scene_fit(config: &RunConfig, target: Target<'_>, resume: Option<TrainState>, quiet: bool) -> Result<FitOutcome> {
    let train = load_scene_split(&config.data, Split::Train)?;
    let val = load_val_split(&config.data)?;
    for w in train.warnings.iter() {
        eprintln!("warning: {w}");
    }
    let device = backend::usable_device(config.backend)?;
    let mut run = match target {
        Target::New { out, stem } => RunDir::create(out, stem)?,
        Target::Existing(path) => RunDir::open_existing(path)?,
    };
    run.write("config.toml", config.to_toml().as_bytes())?;
    let shape = SceneModelConfig::from_run(config, &train);
    let params = shape.init(&device).num_params();
    if let Some(m) = resume.as_ref().and_then(|s| s.model.ngp()) {
        let images = m.config.field.wild.images;
        if images > 0 && images != train.frames.len() {
            bail!(
                "the checkpoint has NeRF-W latents for {images} training images but {} has {}; resume with the same scene",
                train.source.display(),
                train.frames.len()
            );
        }
    }
    if !quiet {
        eprintln!(
            "{} train frames ({} rays, {:.1} MiB), {} params ({:.1} MiB with Adam's moments)",
            train.frames.len(),
            train.num_rays(),
            train.memory_bytes() as f64 / (1024.0 * 1024.0),
            params,
            params as f64 * 12.0 / (1024.0 * 1024.0)
        );
        if config.data.wild.enabled {
            let w = &config.data.wild;
            eprintln!(
                "data.wild: the {} training images are changed (seed {}, exposure ±{} stops, occluders in ~{:.0} %); val/test are not",
                train.frames.len(),
                w.seed,
                w.exposure_stops,
                100.0 * w.occluded_fraction
            );
        }
        if let SceneModelConfig::Mpi(c) = &shape {
            let g = &c.geometry;
            eprintln!(
                "mpi: {} planes of {}×{} texels at depths {:.3}..{:.3}{}",
                g.planes(),
                g.width,
                g.height,
                g.depths.first().copied().unwrap_or(0.0),
                g.depths.last().copied().unwrap_or(0.0),
                if g.ndc.is_some() { " (rays in NDC)" } else { "" }
            );
        }
        if let SceneModelConfig::Ngp(c, Some(s)) = &shape {
            eprintln!(
                "ngp: scene box spans {:.0} px; hash {} levels × {} features, 2^{} rows max, resolution {}..{}; \
                 occupancy grid {}³; step {:.4}",
                s.box_pixels, s.levels, c.field.hash.features, s.log2_table, c.field.hash.base_resolution,
                s.finest_resolution, s.grid_resolution, s.step
            );
        }
    }
    let progress = Progress::new(config.train.steps, quiet, "rays");
    let mut failure: Option<anyhow::Error> = None;
    let fit = fit_scene(config, &train, val.as_ref(), &device, resume, &mut |event| match event {
        SceneEvent::Step(r) => {
            progress.update(&r);
            if let Err(e) = run.log_metrics(&metrics_line(&r, true)) {
                failure.get_or_insert(e);
            }
        }
        SceneEvent::Checkpoint(state) => {
            if let Err(e) = write_scene_checkpoint(&run, config, state) {
                failure.get_or_insert(e);
            }
        }
        SceneEvent::Rollback { at_step, to_step, lr_scale, reason } => {
            progress.println(&format!(
                "warning: {reason} at step {at_step}; rolled back to step {to_step} with the learning rate scaled by {lr_scale}"
            ));
        }
    });
    progress.finish();
    let fit = fit.with_context(|| {
        format!("run directory {} keeps its last good checkpoint (checkpoint.json)", run.path.display())
    })?;
    if let Some(e) = failure {
        return Err(e);
    }
    let (w, h) = (train.frames[0].image.width, train.frames[0].image.height);
    let summary = Summary {
        backend: config.backend.name().into(),
        steps: fit.state.step,
        train_seconds: fit.train_seconds,
        eval_seconds: fit.eval_seconds,
        final_psnr: fit.final_psnr,
        train_psnr: None,
        train_pixels: train.num_rays(),
        val_pixels: val.as_ref().map(|v| v.num_rays()).unwrap_or(0),
        final_ssim: fit.final_ssim,
        params: fit.params,
        samples_per_s: fit.rays_per_s,
        rays_per_s: Some(fit.rays_per_s),
        stopped_by: stop_name(fit.stop),
        data_kind: config.data.kind.name().into(),
        data_path: if config.data.path.is_empty() { "(procedural scene)".into() } else { config.data.path.clone() },
        width: w,
        height: h,
        peak_rss_mib: crate::peak_memory::peak_rss_mib(),
        config_hash: config.hash_hex(),
        nerf_cli_version: env!("CARGO_PKG_VERSION").into(),
        ngp: fit.state.model.ngp().map(|m| {
            let u = m.usage();
            NgpSummary {
                samples_per_ray: fit.samples_per_ray,
                grid_cells: u.grid_cells,
                occupied_cells: u.occupied_cells,
                table_rows: u.table_rows,
                used_rows: u.used_rows,
            }
        }),
    };
    if let (Some(n), false) = (&summary.ngp, quiet) {
        let (rows, used) = (n.table_rows.iter().sum::<usize>(), n.used_rows.iter().sum::<usize>());
        eprintln!(
            "ngp: {:.1} samples per ray; {} of {} grid cells occupied ({:.1} %); {} of {} table rows used ({:.1} %; per level {:?} of {:?})",
            n.samples_per_ray,
            n.occupied_cells,
            n.grid_cells,
            100.0 * n.occupied_cells as f64 / n.grid_cells.max(1) as f64,
            used,
            rows,
            100.0 * used as f64 / rows.max(1) as f64,
            n.used_rows,
            n.table_rows
        );
    }
    run.write("summary.json", serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(FitOutcome { run_dir: run.path.clone(), summary })
}

fn flatten(prefix: &str, v: &toml::Value, out: &mut Vec<(String, String)>) {
    match v {
        toml::Value::Table(t) => {
            for (k, v) in t {
                let p = if prefix.is_empty() { k.clone() } else { format!("{prefix}.{k}") };
                flatten(&p, v, out);
            }
        }
        other => out.push((prefix.to_owned(), other.to_string())),
    }
}

/// Keys whose values differ between two configs, except those a resume may change.
pub fn config_differences(old: &RunConfig, new: &RunConfig) -> Vec<String> {
    let (mut a, mut b) = (Vec::new(), Vec::new());
    flatten("", &toml::Value::try_from(old).unwrap_or(toml::Value::Boolean(false)), &mut a);
    flatten("", &toml::Value::try_from(new).unwrap_or(toml::Value::Boolean(false)), &mut b);
    let allowed = ["train.steps", "train.max_seconds"];
    a.iter()
        .zip(&b)
        .filter(|((ka, va), (_, vb))| va != vb && !allowed.contains(&ka.as_str()))
        .map(|((k, va), (_, vb))| format!("{k}: {va} -> {vb}"))
        .collect()
}

fn resume(run: &Path, sets: &[String], force: bool, quiet: bool) -> Result<FitOutcome> {
    // The checkpoint carries the config it was trained with; config.toml may already show a
    // later (possibly interrupted) resume's settings.
    let info = crate::scene_checkpoint::read_info(run)
        .with_context(|| format!("{} has no scene checkpoint to resume", run.display()))?;
    let origin = format!("{} (checkpoint config)", run.join("checkpoint.json").display());
    let old = nerf_core::config::load_config_str(&info.config, &origin, &[])?.config;
    if info.config_hash != old.hash_hex() {
        bail!("{}: the config stored in checkpoint.json does not match its hash", run.display());
    }
    let new = nerf_core::config::load_config_str(&info.config, &origin, sets)?.config;
    if !new.model.kind.is_scene() {
        bail!("--resume continues scene (NeRF) runs; {} is an image fit", run.display());
    }
    let diffs = config_differences(&old, &new);
    if !diffs.is_empty() && !force {
        bail!(
            "the config differs from the checkpoint's in {} key(s): {}; pass --force to resume anyway",
            diffs.len(),
            diffs.join("; ")
        );
    }
    let device = backend::usable_device(new.backend)?;
    let (state, _) = load_scene_checkpoint(run, &old, &device)?;
    if state.step >= new.train.steps {
        bail!(
            "{} is already at step {} of train.steps = {}; extend it with --set train.steps=N (N > {})",
            run.display(),
            state.step,
            new.train.steps,
            state.step
        );
    }
    run_scene_fit(&new, Target::Existing(run), Some(state), quiet)
}
