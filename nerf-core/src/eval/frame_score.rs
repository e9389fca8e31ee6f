//! Scoring rendered frames against held-out images: PSNR and SSIM on 8-bit round-tripped
//! images, the NeRF-W left-half protocol, and the mean over a split.

use burn::prelude::*;
use nerf_data::{ImageData, SceneSplit};

use crate::config::{EvalAppearance, EvalSection};
use crate::eval::appearance_fit::{LatentFit, fit_appearance};
use crate::eval::frame_render::{FrameRender, render_frame};
use crate::eval::metrics::{psnr, ssim};
use crate::models::nerfw::appearance::Appearance;
use crate::models::scene_model::SceneModel;

/// PSNR and SSIM of a render (8-bit round trip) against frame `frame` of `split`, composited
/// on the split's background.
pub fn frame_quality(render: &FrameRender, split: &SceneSplit, frame: usize) -> (f64, Option<f64>) {
    frame_quality_in(render, split, frame, 0..render.rgb.width)
}

/// [`frame_quality`] on the pixel columns `columns` only.
pub fn frame_quality_in(
    render: &FrameRender,
    split: &SceneSplit,
    frame: usize,
    columns: std::ops::Range<usize>,
) -> (f64, Option<f64>) {
    rgb_quality_in(&render.rgb, split, frame, columns)
}

/// PSNR and SSIM of any colour image (8-bit round trip) against frame `frame` of `split` on
/// the pixel columns `columns`: the scoring of [`frame_quality_in`], for renders and baselines.
pub fn rgb_quality_in(
    rgb: &ImageData,
    split: &SceneSplit,
    frame: usize,
    columns: std::ops::Range<usize>,
) -> (f64, Option<f64>) {
    let crop = |img: &ImageData| {
        let pixels = (0..img.height)
            .flat_map(|r| {
                img.pixels[(r * img.width + columns.start) * 3..(r * img.width + columns.end) * 3].iter().copied()
            })
            .collect();
        ImageData::new(columns.len(), img.height, pixels)
    };
    let target = crop(&split.frames[frame].image.composite(split.background).round_trip_8bit());
    let r8 = crop(&rgb.round_trip_8bit());
    (psnr(&r8.pixels, &target.pixels), ssim(&r8.pixels, &target.pixels, target.width, target.height, 3))
}

/// One held-out image scored as `eval.appearance` says.
#[derive(Debug, Clone)]
pub struct FrameScore {
    pub render: FrameRender,
    pub psnr: f64,
    pub ssim: Option<f64>,
    /// The scored pixel columns (the right half under `"left-half"`).
    pub columns: std::ops::Range<usize>,
}

/// Renders and scores frame `frame` of a held-out `split`: with the mean latent on every
/// pixel, or (`"left-half"`) with a latent fitted on the left half, scored on the right half.
/// The left-half fit needs `model` on an autodiff device (the trainer's, or one loaded on
/// `device.autodiff()` as `nerf-cli eval` does); renders run without gradients on `device`.
pub fn score_frame(
    model: &SceneModel,
    split: &SceneSplit,
    frame: usize,
    eval: &EvalSection,
    device: &Device,
) -> FrameScore {
    let width = split.frames[frame].image.width;
    let columns = scored_columns(eval, width);
    let appearance = match eval.appearance {
        EvalAppearance::Mean => Appearance::Mean,
        EvalAppearance::LeftHalf => {
            let options =
                LatentFit { steps: eval.appearance_steps, lr: eval.appearance_lr, rays: eval.appearance_rays };
            let latent = fit_appearance(model, split, frame, 0..width / 2, &options);
            latent.map_or(Appearance::Mean, |z| {
                Appearance::Latent(Tensor::from_data(TensorData::new(z.clone(), [z.len()]), device))
            })
        }
    };
    let render = render_frame(model, split, frame, eval.chunk, device, &appearance);
    let (psnr, ssim) = frame_quality_in(&render, split, frame, columns.clone());
    FrameScore { render, psnr, ssim, columns }
}

/// Mean PSNR/SSIM over `count` frames evenly spaced through `split` (0 = all), each scored by
/// [`score_frame`].
pub fn validate(
    model: &SceneModel,
    split: &SceneSplit,
    count: usize,
    eval: &EvalSection,
    device: &Device,
) -> (f64, Option<f64>) {
    let frames = validation_frames(split, count);
    let k = frames.len();
    let (mut p, mut s, mut s_count) = (0.0, 0.0, 0usize);
    for frame in frames {
        let score = score_frame(model, split, frame, eval, device);
        let (fp, fs) = (score.psnr, score.ssim);
        p += fp;
        if let Some(fs) = fs {
            s += fs;
            s_count += 1;
        }
    }
    (p / k as f64, (s_count > 0).then(|| s / s_count as f64))
}

/// The frames [`validate`] scores: `count` evenly spaced through `split` (0 = all).
pub fn validation_frames(split: &SceneSplit, count: usize) -> Vec<usize> {
    let n = split.frames.len();
    let k = if count == 0 { n } else { count.min(n) };
    (0..k).map(|j| j * n / k).collect()
}

/// The pixel columns of a `width`-wide held-out image that `eval.appearance` scores (the
/// right half under `"left-half"`).
pub fn scored_columns(eval: &EvalSection, width: usize) -> std::ops::Range<usize> {
    match eval.appearance {
        EvalAppearance::Mean => 0..width,
        EvalAppearance::LeftHalf => width / 2..width,
    }
}
