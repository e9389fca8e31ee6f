//! Argument parsing and the top-level error report.

use std::ffi::OsString;
use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Args, Parser, Subcommand};

/// nerf-cli: fit, compare and trust radiance fields (and coordinate MLPs) with Burn.
#[derive(Debug, Parser)]
#[command(name = "nerf-cli", version, about, long_about = None)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Train a model from a TOML config; writes a run directory.
    Fit(FitArgs),
    /// Print a scene's summary and draw its cameras (the first check when poses look wrong).
    Inspect(crate::commands::inspect::InspectArgs),
    /// Score a trained run on a split: PSNR and SSIM per image, as JSON.
    Eval(crate::commands::eval::EvalArgs),
    /// Render a trained run along a camera path: RGB, depth and opacity images and a GIF.
    Render(crate::commands::render::RenderArgs),
    /// Serve a web page that renders a trained scene run from a camera you drag (orbit, pan,
    /// zoom, fly), with its training cameras, curves and validation frames; saves camera paths.
    View(crate::commands::view::ViewArgs),
    /// Export a trained NeRF or ngp run as a mesh (PLY or OBJ) and a point cloud (PLY), in
    /// the scene's own world coordinates.
    Export(crate::commands::export::ExportArgs),
    /// Run a suite of configs under one time budget; chart PSNR against time and parameters.
    Bench(crate::commands::bench::BenchArgs),
    /// Run a suite over seeds and hyperparameter grids; judge each run ok, collapsed, slow,
    /// diverged, degraded or stalled; chart failure rates (resumable; can emit a Slurm array job).
    Sweep(crate::commands::sweep::SweepArgs),
    /// Write a "wild" copy of a Blender scene (per-image exposure, white balance, tone and
    /// occluders in the training images) for NeRF in the Wild experiments.
    Wild(crate::commands::wild::WildArgs),
    /// Train Stereo Magnification's network (two images → an MPI) on a posed scene's training
    /// images and score it on the held-out views.
    Stereo(crate::commands::stereo::StereoArgs),
    /// Pose a folder of photos or a video with COLMAP (and ffmpeg): writes a capture that
    /// configs/colmap-ngp.toml fits.
    Process(crate::commands::process::ProcessArgs),
}

#[derive(Debug, Args)]
#[command(group(clap::ArgGroup::new("start").required(true).args(["config", "resume"])))]
pub struct FitArgs {
    /// The TOML config (see configs/README.md for every key).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Continue the run in RUN_DIR from its last checkpoint (extend it with --set train.steps=N).
    #[arg(long, value_name = "RUN_DIR", conflicts_with = "out")]
    pub resume: Option<PathBuf>,
    /// With --resume: go on even though the config differs from the checkpoint's.
    #[arg(long, requires = "resume")]
    pub force: bool,
    /// Run directory to create (default: runs/<config name>, numbered if taken).
    #[arg(long, value_name = "RUN_DIR")]
    pub out: Option<PathBuf>,
    /// Override a config key: dotted TOML key = TOML value (repeatable), e.g.
    /// --set train.steps=500 --set backend=\"wgpu\".
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Do not draw the progress bar.
    #[arg(long)]
    pub quiet: bool,
    /// Serve the viewer (as `nerf-cli view`) while training: renders come from a snapshot of
    /// the weights taken between steps, so training is unchanged. After the last step it keeps
    /// serving the final weights until Ctrl-C, unless --view-exit.
    #[arg(long)]
    pub view: bool,
    /// The viewer's port (default 7007, or a free one when taken; 0: any free port).
    #[arg(long, value_name = "PORT", requires = "view")]
    pub view_port: Option<u16>,
    /// The viewer's address (default 127.0.0.1: this machine only).
    #[arg(long, value_name = "HOST", requires = "view")]
    pub view_host: Option<String>,
    /// With --view: stop serving when training ends (for scripts).
    #[arg(long, requires = "view")]
    pub view_exit: bool,
    /// Refuse a config whose estimated memory exceeds this (default: the memory the machine
    /// has available), e.g. 16GiB.
    #[arg(long, value_name = "SIZE")]
    pub max_memory: Option<crate::args::MemorySize>,
}

/// Parses `args`, runs the command, prints one clear error line on failure.
pub fn main_with_args<I, T>(args: I) -> ExitCode
where
    I: IntoIterator<Item = T>,
    T: Into<OsString> + Clone,
{
    let cli = match Cli::try_parse_from(args) {
        Ok(cli) => cli,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() { ExitCode::from(2) } else { ExitCode::SUCCESS };
        }
    };
    let result = match cli.command {
        Command::Fit(args) => crate::commands::fit::fit_command(&args),
        Command::Inspect(args) => crate::commands::inspect::inspect_command(&args),
        Command::Eval(args) => crate::commands::eval::eval_command(&args),
        Command::Render(args) => crate::commands::render::render_command(&args),
        Command::View(args) => crate::commands::view::view_command(&args),
        Command::Export(args) => crate::commands::export::export_command(&args),
        Command::Bench(args) => crate::commands::bench::bench_command(&args),
        Command::Sweep(args) => crate::commands::sweep::sweep_command(&args),
        Command::Wild(args) => crate::commands::wild::wild_command(&args),
        Command::Stereo(args) => crate::commands::stereo::stereo_command(&args),
        Command::Process(args) => crate::commands::process::process_command(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            // A sweep asks for the reason in a file of its own (nerf_run::sweep::execute).
            if let Some(path) = std::env::var_os(nerf_run::sweep::execute::ERROR_FILE_ENV) {
                let _ = nerf_data::atomic_write(std::path::Path::new(&path), format!("{e:#}\n").as_bytes());
            }
            // Ctrl-C during a fit (its checkpoint written): 128 + SIGINT, as a shell reports it.
            let interrupted = e.chain().any(|c| {
                matches!(
                    c.downcast_ref::<nerf_core::train::FitError>(),
                    Some(nerf_core::train::FitError::Interrupted { .. })
                )
            });
            if interrupted { ExitCode::from(130) } else { ExitCode::FAILURE }
        }
    }
}
