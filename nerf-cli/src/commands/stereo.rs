//! `nerf-cli stereo --config FILE [--out RUN_DIR] [--set KEY=VALUE]... [--quiet]`: trains Stereo
//! Magnification's network (a small UNet from a reference image and the plane-sweep volume of
//! a second image to an MPI) on triplets of a posed scene's training images, then predicts
//! every held-out view from its two nearest training images and scores it. Writes the run
//! directory: `config.toml`, `metrics.jsonl`, `stereo.json` (scores, seconds, which images each
//! view used), `mpi-net.bpk` (the weights) and `stereo-val/<view>.png`.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use burn::module::Module;
use nerf_core::config::{ModelKind, load_config};
use nerf_core::models::mpi::MpiNetConfig;
use nerf_core::train::fit_stereo;
use nerf_data::{Split, load_split, load_val_split};
use nerf_run::run::metrics_line::MetricsLine;
use nerf_run::run::run_dir::RunDir;
use serde::{Deserialize, Serialize};

use crate::backend;
use crate::progress::Progress;

/// Arguments of `stereo`.
#[derive(Debug, clap::Args)]
pub struct StereoArgs {
    /// The TOML config: a posed scene, `model.kind = "mpi"` ([model.mpi] planes, net_width,
    /// net_neighbours) and [train].
    #[arg(long, value_name = "FILE")]
    pub config: PathBuf,
    /// Run directory to create (default: runs/<config name>-stereo, numbered if taken).
    #[arg(long, value_name = "RUN_DIR")]
    pub out: Option<PathBuf>,
    /// Override a config key (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Do not draw the progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `stereo.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StereoReport {
    pub backend: String,
    pub steps: usize,
    pub train_seconds: f64,
    pub params: usize,
    pub network: MpiNetConfig,
    /// Mean over the held-out views (none without a val split).
    pub psnr: Option<f64>,
    pub ssim: Option<f64>,
    /// Mean PSNR of copying each view's nearest training image.
    pub copy_psnr: Option<f64>,
    pub views: Vec<StereoViewReport>,
}

/// One held-out view of `stereo.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct StereoViewReport {
    pub name: String,
    pub psnr: f64,
    pub ssim: Option<f64>,
    /// The training images it was predicted from (reference, source).
    pub reference: String,
    pub source: String,
    /// PSNR of the reference image itself against the view (copying the nearest image).
    pub copy_psnr: f64,
}

fn file_stem(name: &str) -> String {
    Path::new(name).file_stem().map_or_else(|| name.replace('/', "_"), |s| s.to_string_lossy().into_owned())
}

pub(crate) fn stereo_command(args: &StereoArgs) -> Result<()> {
    let loaded = load_config(&args.config, &args.sets)?;
    let config = &loaded.config;
    if config.model.kind != ModelKind::Mpi {
        bail!(
            "stereo trains an MPI network: set model.kind = \"mpi\" ({} sets \"{}\")",
            loaded.origin("model.kind"),
            config.model.kind
        );
    }
    if config.train.lr_decay_seconds > 0.0 {
        let origin = loaded.origin("train.lr_decay_seconds");
        bail!("{origin}: train.lr_decay_seconds is the scene fit's clock schedule; stereo decays by steps");
    }
    let train = load_split(&config.data, Split::Train)?;
    if train.frames.len() < 3 {
        bail!("{}: stereo needs at least 3 training images (it has {})", train.source.display(), train.frames.len());
    }
    let val = load_val_split(&config.data)?;
    let device = backend::usable_device(config.backend)?;
    let stem =
        format!("{}-stereo", args.config.file_stem().map_or("stereo".into(), |s| s.to_string_lossy().into_owned()));
    let mut run = RunDir::create(args.out.as_deref(), &stem)?;
    run.write("config.toml", config.to_toml().as_bytes())?;
    let progress = Progress::new(config.train.steps, args.quiet, "rays");
    let mut failure = None;
    let fit = fit_stereo(config, &train, val.as_ref(), &device, &mut |r| {
        progress.update(&r);
        if let Err(e) = run.log_metrics(&MetricsLine::from_report(&r, true)) {
            failure.get_or_insert(e);
        }
    });
    progress.finish();
    let fit = fit.context("stereo training failed")?;
    if let Some(e) = failure {
        return Err(e);
    }
    let bytes = fit.net.clone().into_record().into_bytes().context("cannot serialise the network")?;
    run.write("mpi-net.bpk", &bytes)?;
    let dir = run.path.join("stereo-val");
    std::fs::create_dir_all(&dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let mut views = Vec::new();
    for v in &fit.views {
        v.render.rgb.save_png(&dir.join(format!("{}.png", file_stem(&v.name))))?;
        views.push(StereoViewReport {
            name: v.name.clone(),
            psnr: v.psnr,
            ssim: v.ssim,
            reference: train.frames[v.reference].name.clone(),
            source: train.frames[v.source].name.clone(),
            copy_psnr: v.copy_psnr,
        });
    }
    let n = views.len() as f64;
    let mean = |f: &dyn Fn(&StereoViewReport) -> f64| (!views.is_empty()).then(|| views.iter().map(f).sum::<f64>() / n);
    let (psnr, copy_psnr) = (mean(&|v| v.psnr), mean(&|v| v.copy_psnr));
    let ssims: Vec<f64> = views.iter().filter_map(|v| v.ssim).collect();
    let report = StereoReport {
        backend: config.backend.to_string(),
        steps: fit.steps,
        train_seconds: fit.train_seconds,
        params: fit.params,
        network: fit.config,
        psnr,
        ssim: (!ssims.is_empty()).then(|| ssims.iter().sum::<f64>() / ssims.len() as f64),
        copy_psnr,
        views,
    };
    run.write("stereo.json", serde_json::to_string_pretty(&report)?.as_bytes())?;
    let scores = match (report.psnr, report.copy_psnr) {
        (Some(p), Some(c)) => format!(
            "held-out views {p:.2} dB{} (copying the nearest training image: {c:.2} dB)",
            report.ssim.map_or(String::new(), |s| format!(", SSIM {s:.3}"))
        ),
        _ => "no held-out views to score".to_owned(),
    };
    println!(
        "stereo: {} steps in {:.0} s ({} params); {scores} -> {}",
        report.steps,
        report.train_seconds,
        report.params,
        run.path.display()
    );
    Ok(())
}
