//! `nerf-cli process (--images DIR | --video FILE) --out CAPTURE`: runs COLMAP (and ffmpeg)
//! to make a capture `configs/colmap-ngp.toml` fits (`nerf_run::process`).

use std::io::Write;
use std::path::PathBuf;

use anyhow::Result;
use nerf_run::process::{CameraSharing, Matcher, ProcessEvent, ProcessOptions, Source, process};

/// Arguments of `process`.
#[derive(Debug, clap::Args)]
#[command(group(clap::ArgGroup::new("source").required(true).args(["images", "video"])))]
pub struct ProcessArgs {
    /// A folder of photos (PNG or JPEG).
    #[arg(long, value_name = "DIR")]
    pub images: Option<PathBuf>,
    /// A video; its frames are chosen by ffmpeg and sharpness.
    #[arg(long, value_name = "FILE")]
    pub video: Option<PathBuf>,
    /// The capture folder to create (it must not exist).
    #[arg(long, value_name = "CAPTURE")]
    pub out: PathBuf,
    /// With --video: frames to keep.
    #[arg(long, value_name = "N", default_value_t = 100, requires = "video")]
    pub frames: usize,
    /// COLMAP's camera model: SIMPLE_RADIAL, RADIAL, OPENCV, PINHOLE or SIMPLE_PINHOLE.
    #[arg(long, value_name = "MODEL", default_value = "SIMPLE_RADIAL")]
    pub camera_model: String,
    /// One camera shared by every image, or one per image (photos of different sizes or zooms):
    /// single, per-image.
    #[arg(long, default_value = "single")]
    pub camera: CameraSharing,
    /// Which pairs COLMAP matches: auto (exhaustive for up to 300 photos, else sequential),
    /// exhaustive, sequential.
    #[arg(long, default_value = "auto")]
    pub matcher: Matcher,
    /// Also write images_F downscaled by F (repeatable, e.g. --downscale 2 --downscale 4).
    #[arg(long = "downscale", value_name = "F")]
    pub downscales: Vec<usize>,
    /// Give up after this many seconds (COLMAP and ffmpeg are stopped; the log is kept).
    #[arg(long, value_name = "SECONDS")]
    pub timeout: Option<f64>,
    /// The colmap program.
    #[arg(long, value_name = "PATH", default_value = "colmap")]
    pub colmap: PathBuf,
    /// The ffmpeg program.
    #[arg(long, value_name = "PATH", default_value = "ffmpeg")]
    pub ffmpeg: PathBuf,
}

pub(crate) fn process_command(args: &ProcessArgs) -> Result<()> {
    let timeout = nerf_run::process::timeout_from_seconds(args.timeout)?;
    let source = match (&args.images, &args.video) {
        (Some(dir), _) => Source::Images(dir.clone()),
        (None, Some(path)) => Source::Video { path: path.clone(), frames: args.frames },
        (None, None) => anyhow::bail!("--images or --video is required"),
    };
    let options = ProcessOptions {
        source,
        out: args.out.clone(),
        camera_model: args.camera_model.clone(),
        camera: args.camera,
        matcher: args.matcher,
        downscales: args.downscales.clone(),
        timeout,
        colmap: args.colmap.clone(),
        ffmpeg: args.ffmpeg.clone(),
    };
    // A progress line is rewritten in place (`\r`) and ended by the stage's summary.
    let mut open_line = false;
    let mut on_event = |e: ProcessEvent| {
        let (line, ends) = e.line();
        open_line = !ends;
        let mut err = std::io::stderr();
        let _ = if ends { writeln!(err, "{line}") } else { write!(err, "{line}") };
    };
    let result = process(&options, &mut on_event);
    if open_line {
        eprintln!();
    }
    let report = result?;
    println!(
        "process: {} of {} images registered ({} points) in {:.1} s -> {} (COLMAP's log: colmap.log; fit it with \
         nerf-cli fit --config configs/colmap-ngp.toml --set data.path={})",
        report.registered,
        report.images,
        report.points,
        report.seconds,
        args.out.display(),
        args.out.display()
    );
    Ok(())
}
