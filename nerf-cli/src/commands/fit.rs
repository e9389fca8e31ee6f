//! `nerf-cli fit --config FILE [--out RUN_DIR] [--set KEY=VALUE]...`

use std::path::Path;

use anyhow::{Context, Result, bail};
use nerf_core::config::{DataKind, LoadedConfig, RunConfig, load_config};
use nerf_core::{FitEvent, ImageFit, StopReason, fit_image};
use nerf_data::{ImageData, procedural_image};
use serde_json::json;

use crate::progress::Progress;
use crate::{FitArgs, RunDir, Summary, backend, write_checkpoint};

/// A finished fit: the run directory and its summary.
#[derive(Debug)]
pub struct FitOutcome {
    pub run_dir: std::path::PathBuf,
    pub summary: Summary,
}

pub(crate) fn fit_command(args: &FitArgs) -> Result<()> {
    let loaded = load_config(&args.config, &args.sets)?;
    let stem = args.config.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "run".into());
    let outcome = run_fit(&loaded, args.out.as_deref(), &stem, args.quiet)?;
    let s = &outcome.summary;
    let ssim = s.final_ssim.map(|v| format!(", SSIM {v:.4}")).unwrap_or_default();
    println!(
        "fit: {} steps in {:.1} s on {} ({:.0} samples/s), PSNR {:.2} dB{ssim}, {} params -> {}",
        s.steps,
        s.train_seconds,
        s.backend,
        s.samples_per_s,
        s.final_psnr,
        s.params,
        outcome.run_dir.display()
    );
    Ok(())
}

fn load_image(config: &RunConfig) -> Result<ImageData> {
    if config.data.path.is_empty() {
        return Ok(procedural_image(config.data.image_size));
    }
    Ok(ImageData::load(Path::new(&config.data.path))?)
}

/// Runs a fit for a loaded config, writing the run directory (`out`, or `runs/<stem>`).
pub fn run_fit(loaded: &LoadedConfig, out: Option<&Path>, stem: &str, quiet: bool) -> Result<FitOutcome> {
    let config = &loaded.config;
    if config.data.kind != DataKind::Image {
        bail!(
            "data.kind = \"{}\" ({}) is not supported by `fit` yet; this build fits kind = \"image\"",
            config.data.kind.name(),
            loaded.origin("data.kind")
        );
    }
    let target = load_image(config)?;
    backend::available(config.backend).map_err(|e| anyhow::anyhow!("backend \"{}\": {e}", config.backend.name()))?;
    let device = backend::device(config.backend);

    let mut run = RunDir::create(out, stem)?;
    run.write("config.toml", loaded.to_toml().as_bytes())?;
    target.save_png(&run.file("target.png"))?;

    let progress = Progress::new(config.train.steps, quiet);
    let mut failure: Option<anyhow::Error> = None;
    let fit: Result<ImageFit, _> = fit_image(config, &target, &device, &mut |event| match event {
        FitEvent::Step(r) => {
            progress.update(&r);
            let mut line = json!({
                "step": r.step, "elapsed_s": r.elapsed_s, "loss": r.loss, "psnr": r.psnr,
                "lr": r.lr, "samples_per_s": r.samples_per_s,
            });
            if let Some(v) = r.val_psnr {
                line["val_psnr"] = json!(v);
            }
            if let Err(e) = run.log_metrics(&line) {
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
        train_psnr: fit.train_psnr,
        train_pixels: fit.train_pixels,
        val_pixels: fit.val_pixels,
        final_ssim: fit.final_ssim,
        params: fit.params,
        samples_per_s: fit.samples_per_s,
        rays_per_s: None,
        stopped_by: match fit.stop {
            StopReason::Steps => "steps".into(),
            StopReason::MaxSeconds => "max_seconds".into(),
        },
        data_kind: config.data.kind.name().into(),
        data_path: if config.data.path.is_empty() { "(embedded procedural image)".into() } else { config.data.path.clone() },
        width: target.width,
        height: target.height,
        config_hash: format!("{:016x}", config.hash()),
        nerf_cli_version: env!("CARGO_PKG_VERSION").into(),
    };
    run.write("summary.json", serde_json::to_string_pretty(&summary)?.as_bytes())?;
    Ok(FitOutcome { run_dir: run.path.clone(), summary })
}
