//! `nerf-cli eval --run RUN_DIR [--split val|test] [--data PATH] [--out FILE.json] [--appearance mean|left-half]`

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use nerf_core::config::{EvalAppearance, ModelKind};
use nerf_core::eval::{image_quality, render_image, score_frame};
use nerf_data::{Split, load_split};
use nerf_run::run::image_checkpoint::load_checkpoint_model;
use nerf_run::run::image_target::load_image;
use nerf_run::run::open::run_config;
use nerf_run::run::scene_checkpoint::load_scene_model;
use serde::{Deserialize, Serialize};

use crate::args::{AppearanceArg, SplitArg};
use crate::backend;

/// Arguments of `eval`.
#[derive(Debug, clap::Args)]
pub struct EvalArgs {
    /// The run directory (config.toml + checkpoint).
    #[arg(long, value_name = "RUN_DIR")]
    pub run: PathBuf,
    /// Which split to score.
    #[arg(long, value_enum, default_value_t = SplitArg::Val)]
    pub split: SplitArg,
    /// Point the model at another copy of its scene (same format); only that split's files are read.
    #[arg(long, value_name = "PATH")]
    pub data: Option<PathBuf>,
    /// Where to write the JSON (default: RUN_DIR/eval-<split>.json); it is printed too.
    #[arg(long, value_name = "FILE.json")]
    pub out: Option<PathBuf>,
    /// NeRF-W models: score with the mean appearance latent (every pixel), or with a latent
    /// fitted on each image's left half, scoring the right half (default: the config's
    /// eval.appearance).
    #[arg(long, value_enum)]
    pub appearance: Option<AppearanceArg>,
    /// Also write each image's target, as it is scored (composited on the scene's background,
    /// 8-bit), to eval-<split>/targets/, under the render's file name.
    #[arg(long)]
    pub targets: bool,
    /// Rays per render call (default: the run's eval.chunk); each call's samples stay within
    /// the model's render budget whatever the chunk.
    #[arg(long, value_name = "N", value_parser = clap::value_parser!(u32).range(1..=1_048_576))]
    pub chunk: Option<u32>,
}

/// One image's scores.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct ImageScore {
    pub name: String,
    pub psnr: f64,
    pub ssim: Option<f64>,
}

/// eval's JSON (the CLI contract's fields, plus timing).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct EvalReport {
    pub split: String,
    pub psnr: f64,
    pub ssim: Option<f64>,
    pub images: Vec<ImageScore>,
    pub seconds: f64,
    /// `"mean"` (every pixel scored) or `"left-half"` (latent fitted on the left half, the
    /// right half scored).
    #[serde(default)]
    pub appearance: String,
}

/// A frame's name as the stem of its render's file: an image extension dropped (LLFF's
/// `images_8/image008.png` is written as `images_8_image008.png`, not `….png.png`), and
/// characters other than letters, digits, `-`, `_` and `.` replaced by `_`, leading `./` and
/// dots dropped (a Blender split's `./val/r_0` was written as the hidden file `._val_r_0.png`).
fn file_name(name: &str) -> String {
    let name = name.trim_start_matches(['.', '/']);
    let lower = name.to_ascii_lowercase();
    let stem =
        [".png", ".jpg", ".jpeg"].iter().find(|e| lower.ends_with(*e)).map_or(name, |e| &name[..name.len() - e.len()]);
    stem.chars().map(|c| if c.is_ascii_alphanumeric() || c == '-' || c == '_' || c == '.' { c } else { '_' }).collect()
}

pub(crate) fn eval_command(args: &EvalArgs) -> Result<()> {
    let started = std::time::Instant::now();
    let mut config = run_config(&args.run, args.data.as_deref())?;
    if let Some(a) = args.appearance {
        config.eval.appearance = a.into();
    }
    config.eval.chunk = args.chunk.map_or(config.eval.chunk, |c| c as usize);
    let split = Split::from(args.split);
    let device = backend::usable_device(config.backend)?;
    let out_dir = args.run.join(format!("eval-{split}"));
    // The output folder is made only once the model and the data have loaded, so a failed eval
    // leaves nothing behind.
    let create = |dir: &std::path::Path| {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))
    };
    let mut images = Vec::new();
    match config.model.kind {
        ModelKind::Mlp => {
            let (_, model, _) = load_checkpoint_model(&args.run, &device)?;
            let target = load_image(&config)?;
            create(&out_dir)?;
            let render = render_image(&model, target.width, target.height, &device);
            let (psnr, ssim) = image_quality(&render, &target);
            render.save_png(&out_dir.join("image.png"))?;
            if args.targets {
                create(&out_dir.join("targets"))?;
                target.save_png(&out_dir.join("targets").join("image.png"))?;
            }
            images.push(ImageScore { name: "image".into(), psnr, ssim });
        }
        ModelKind::Nerf | ModelKind::Ngp | ModelKind::Mpi => {
            // The left-half latent fit differentiates through the (frozen) model.
            let model_device = if config.eval.appearance == EvalAppearance::LeftHalf {
                device.clone().autodiff()
            } else {
                device.clone()
            };
            let (model, _) = load_scene_model(&args.run, &model_device)?;
            let scene = load_split(&config.data, split)?;
            create(&out_dir)?;
            if args.targets {
                create(&out_dir.join("targets"))?;
            }
            for (i, frame) in scene.frames.iter().enumerate() {
                let score = score_frame(&model, &scene, i, &config.eval, &device);
                let file = format!("{}.png", file_name(&frame.name));
                score.render.rgb.save_png(&out_dir.join(&file))?;
                if args.targets {
                    frame.image.composite(scene.background).save_png(&out_dir.join("targets").join(&file))?;
                }
                images.push(ImageScore { name: frame.name.clone(), psnr: score.psnr, ssim: score.ssim });
            }
        }
    }
    if images.is_empty() {
        bail!("the {} split has no images", split);
    }
    let n = images.len() as f64;
    let psnr = images.iter().map(|i| i.psnr).sum::<f64>() / n;
    let ssims: Vec<f64> = images.iter().filter_map(|i| i.ssim).collect();
    let ssim = (!ssims.is_empty()).then(|| ssims.iter().sum::<f64>() / ssims.len() as f64);
    let appearance = config.eval.appearance.to_string();
    let report = EvalReport {
        split: split.to_string(),
        psnr,
        ssim,
        images,
        seconds: started.elapsed().as_secs_f64(),
        appearance,
    };
    let text = serde_json::to_string_pretty(&report)?;
    let out = args.out.clone().unwrap_or_else(|| args.run.join(format!("eval-{split}.json")));
    nerf_data::atomic_write(&out, text.as_bytes())?;
    println!("{text}");
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::file_name;

    #[test]
    fn render_file_names_drop_the_image_extension() {
        assert_eq!(file_name("images_8/image008.png"), "images_8_image008");
        assert_eq!(file_name("frames/IMG_01.JPG"), "frames_IMG_01");
        assert_eq!(file_name("./val/r_0"), "val_r_0");
        assert_eq!(file_name(".hidden.png"), "hidden");
        assert_eq!(file_name("val_000"), "val_000");
    }
}
