//! `nerf-cli process (--images DIR | --video FILE) --out CAPTURE`: runs COLMAP (and ffmpeg)
//! to make a capture `configs/colmap-ngp.toml` fits (`nerf_run::process`).

use std::io::Write;
use std::path::PathBuf;
use std::time::Duration;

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
    /// One camera shared by every image, or one per image (photos of different sizes or zooms).
    #[arg(long, value_enum, default_value = "single")]
    pub camera: CameraArg,
    /// Which pairs COLMAP matches (auto: exhaustive for up to 300 photos, else sequential).
    #[arg(long, value_enum, default_value = "auto")]
    pub matcher: MatcherArg,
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

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum CameraArg {
    Single,
    PerImage,
}

#[derive(Debug, Clone, Copy, clap::ValueEnum)]
pub enum MatcherArg {
    Auto,
    Exhaustive,
    Sequential,
}

pub(crate) fn process_command(args: &ProcessArgs) -> Result<()> {
    let timeout = match args.timeout {
        Some(s) if !(s.is_finite() && s > 0.0 && s <= 1e7) => anyhow::bail!("--timeout {s}: seconds, from 0 to 10^7"),
        s => s.map(Duration::from_secs_f64),
    };
    let source = match (&args.images, &args.video) {
        (Some(dir), _) => Source::Images(dir.clone()),
        (None, Some(path)) => Source::Video { path: path.clone(), frames: args.frames },
        (None, None) => anyhow::bail!("--images or --video is required"),
    };
    let options = ProcessOptions {
        source,
        out: args.out.clone(),
        camera_model: args.camera_model.clone(),
        camera: match args.camera {
            CameraArg::Single => CameraSharing::Single,
            CameraArg::PerImage => CameraSharing::PerImage,
        },
        matcher: match args.matcher {
            MatcherArg::Auto => Matcher::Auto,
            MatcherArg::Exhaustive => Matcher::Exhaustive,
            MatcherArg::Sequential => Matcher::Sequential,
        },
        downscales: args.downscales.clone(),
        timeout,
        colmap: args.colmap.clone(),
        ffmpeg: args.ffmpeg.clone(),
    };
    let mut err = std::io::stderr();
    // A progress line is rewritten in place (`\r`) and ended by the stage's summary.
    let mut open_line = false;
    let mut on_event = |e: ProcessEvent| {
        open_line = matches!(e, ProcessEvent::Progress { .. });
        let _ = match e {
            ProcessEvent::Stage { stage, detail } => writeln!(err, "{stage}: {detail}"),
            ProcessEvent::Progress { stage, done, total: Some(t), what } => {
                write!(err, "\r  {stage}: {done}/{t} {what}")
            }
            ProcessEvent::Progress { stage, done, total: None, what } => write!(err, "\r  {stage}: {done} {what}"),
            ProcessEvent::Done { stage, seconds, summary } => {
                writeln!(err, "\r  {stage} done in {seconds:.1} s: {summary}")
            }
            ProcessEvent::Note(note) => writeln!(err, "  note: {note}"),
        };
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
