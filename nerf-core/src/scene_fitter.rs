//! Fits a [`SceneModel`] to a posed scene: random ray batches → render (NeRF: coarse + fine,
//! the sum of both MSEs; NGP: marched samples, its occupancy grid updated every
//! `grid_update_every` steps) → Adam, with NeRF's exponential learning-rate decay, an optional
//! central precrop for the first steps, periodic validation, checkpoints and a divergence guard.
//!
//! Like the image fitter it prints nothing: progress, checkpoints and rollbacks are reported
//! as [`SceneEvent`] values. Batches and jitter are drawn from one CPU [`Rng`] whose state is
//! part of every checkpoint, so a resumed run continues the same random stream.

use std::time::Instant;

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::Gradients;
use nerf_data::{BatchOptions, ImageData, RayBatchCpu, SceneSplit};

use crate::config::{Background, DivergencePolicy, EvalAppearance, EvalSection, ModelKind, RunConfig};
use crate::metrics::{psnr, psnr_from_mse, ssim};
use crate::{Appearance, FitError, LatentFit, Rng, SceneModel, SceneModelConfig, StepReport, StopReason, fit_appearance};

/// The resumable state of a scene fit.
#[derive(Clone)]
pub struct TrainState {
    pub model: SceneModel,
    pub optim: ModuleOptimizer,
    pub rng: Rng,
    /// Completed steps.
    pub step: usize,
    /// Multiplier on the scheduled learning rate (halved by each rollback).
    pub lr_scale: f64,
    /// NGP: the fraction of samples early termination culled when it last ran (it runs while
    /// this is ≥ 0.2, and every 8 steps otherwise).
    pub culled: f64,
}

impl std::fmt::Debug for TrainState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("TrainState").field("step", &self.step).field("lr_scale", &self.lr_scale).finish_non_exhaustive()
    }
}

impl TrainState {
    /// A fresh state: the model `config` describes for `train` (weights seeded on the CPU),
    /// Adam, the batch generator seeded from `config.seed`.
    pub fn new(config: &RunConfig, train: &SceneSplit, device: &Device) -> Self {
        Self {
            model: SceneModelConfig::from_run(config, train).init(&device.clone().autodiff()),
            optim: optimizer(config),
            rng: Rng::new(config.seed, 0x7261_7973), // stream "rays"
            step: 0,
            lr_scale: 1.0,
            culled: 1.0,
        }
    }
}

/// What the scene fitter reports.
#[derive(Debug)]
pub enum SceneEvent<'a> {
    Step(StepReport),
    /// A checkpoint is due (every `train.checkpoint_every` steps and at the end).
    Checkpoint(&'a TrainState),
    /// Training went back to the state at `to_step` with a lower learning rate.
    Rollback { at_step: usize, to_step: usize, lr_scale: f64, reason: String },
}

/// The result of a scene fit.
#[derive(Debug)]
pub struct SceneFit {
    pub state: TrainState,
    pub train_seconds: f64,
    pub eval_seconds: f64,
    /// Mean val PSNR over the validation images (8-bit round trip), or the mean training
    /// batch PSNR of the last step when there is no val split.
    pub final_psnr: f64,
    pub final_ssim: Option<f64>,
    pub params: usize,
    pub rays_per_s: f64,
    /// Field evaluations (with gradients) per training ray, over this call's steps (since the
    /// resume, for a resumed run).
    pub samples_per_ray: f64,
    pub stop: StopReason,
}

/// A rendered image with its depth and opacity maps.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRender {
    pub rgb: ImageData,
    /// `[height · width]` expected ray parameter.
    pub depth: Vec<f32>,
    /// `[height · width]` accumulated opacity.
    pub opacity: Vec<f32>,
    /// NeRF-W renders of a training image: the static and the transient field alone.
    pub layers: Option<FrameLayers>,
}

/// The two fields of a NeRF-W render, each composited alone on the background.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLayers {
    pub static_rgb: ImageData,
    pub transient_rgb: ImageData,
}

/// Renders a CPU ray batch with `model` (no gradients) in chunks of `chunk` rays, with the
/// latents `appearance` picks.
pub fn render_batch(model: &SceneModel, rays: &RayBatchCpu, width: usize, height: usize, chunk: usize, device: &Device, appearance: &Appearance) -> FrameRender {
    let model = model.valid();
    let appearance = match appearance {
        Appearance::Latent(z) => Appearance::Latent(Tensor::from_data(z.clone().into_data(), device)),
        other => other.clone(),
    };
    let n = rays.len();
    let (mut rgb, mut depth, mut opacity) = (Vec::with_capacity(n * 3), Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut static_rgb, mut transient_rgb) = (Vec::new(), Vec::new());
    let values = |t: Tensor<2>| -> Vec<f32> { t.into_data().convert::<f32>().iter::<f32>().collect() };
    let colours = |t: Tensor<2>| -> Vec<f32> { values(t).into_iter().map(|v| v.clamp(0.0, 1.0)).collect() };
    let mut start = 0;
    while start < n {
        let len = chunk.max(1).min(n - start);
        let part = rays.slice(start, len);
        let out = model.forward(&part, device, 0, true, None, &appearance);
        let best = &out.render;
        rgb.extend(colours(best.rgb.clone()));
        depth.extend(values(best.depth.clone().unsqueeze_dim::<2>(1)));
        opacity.extend(values(best.opacity.clone().unsqueeze_dim::<2>(1)));
        if let Some((s, t)) = out.transient.as_ref().and_then(|t| t.static_only.as_ref().zip(t.transient_only.as_ref())) {
            static_rgb.extend(colours(s.rgb.clone()));
            transient_rgb.extend(colours(t.rgb.clone()));
        }
        start += len;
    }
    let layers = (static_rgb.len() == n * 3 && n > 0).then(|| FrameLayers {
        static_rgb: ImageData::new(width, height, static_rgb),
        transient_rgb: ImageData::new(width, height, transient_rgb),
    });
    FrameRender { rgb: ImageData::new(width, height, rgb), depth, opacity, layers }
}

/// Renders frame `frame` of `split` on the split's background.
pub fn render_frame(model: &SceneModel, split: &SceneSplit, frame: usize, chunk: usize, device: &Device, appearance: &Appearance) -> FrameRender {
    let f = &split.frames[frame];
    let rays = split.image_rays(frame, 0, f.image.len());
    render_batch(model, &rays, f.image.width, f.image.height, chunk, device, appearance)
}

/// PSNR and SSIM of a render (8-bit round trip) against frame `frame` of `split`, composited
/// on the split's background.
pub fn frame_quality(render: &FrameRender, split: &SceneSplit, frame: usize) -> (f64, Option<f64>) {
    frame_quality_in(render, split, frame, 0..render.rgb.width)
}

/// [`frame_quality`] on the pixel columns `columns` only.
pub fn frame_quality_in(render: &FrameRender, split: &SceneSplit, frame: usize, columns: std::ops::Range<usize>) -> (f64, Option<f64>) {
    let crop = |img: &ImageData| {
        let pixels = (0..img.height).flat_map(|r| img.pixels[(r * img.width + columns.start) * 3..(r * img.width + columns.end) * 3].iter().copied()).collect();
        ImageData::new(columns.len(), img.height, pixels)
    };
    let target = crop(&split.frames[frame].image.composite(split.background).round_trip_8bit());
    let r8 = crop(&render.rgb.round_trip_8bit());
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
pub fn score_frame(model: &SceneModel, split: &SceneSplit, frame: usize, eval: &EvalSection, device: &Device) -> FrameScore {
    let width = split.frames[frame].image.width;
    let (appearance, columns) = match eval.appearance {
        EvalAppearance::Mean => (Appearance::Mean, 0..width),
        EvalAppearance::LeftHalf => {
            let options = LatentFit { steps: eval.appearance_steps, lr: eval.appearance_lr, rays: eval.appearance_rays };
            let latent = fit_appearance(model, split, frame, 0..width / 2, &options);
            (latent.map_or(Appearance::Mean, |z| Appearance::Latent(Tensor::from_data(TensorData::new(z.clone(), [z.len()]), device))), width / 2..width)
        }
    };
    let render = render_frame(model, split, frame, eval.chunk, device, &appearance);
    let (psnr, ssim) = frame_quality_in(&render, split, frame, columns.clone());
    FrameScore { render, psnr, ssim, columns }
}

/// Mean PSNR/SSIM over `count` frames evenly spaced through `split` (0 = all), each scored by
/// [`score_frame`].
pub fn validate(model: &SceneModel, split: &SceneSplit, count: usize, eval: &EvalSection, device: &Device) -> (f64, Option<f64>) {
    let n = split.frames.len();
    let k = if count == 0 { n } else { count.min(n) };
    let (mut p, mut s, mut s_count) = (0.0, 0.0, 0usize);
    for j in 0..k {
        let frame = j * n / k;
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

/// Sums |g| over every gradient, read once: finite iff every gradient is.
struct GradientCheck<'a> {
    grads: &'a Gradients,
    total: Option<Tensor<1>>,
}

impl ModuleVisitor for GradientCheck<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = param.val().grad(self.grads) {
            let s = g.abs().sum();
            self.total = Some(match self.total.take() {
                Some(t) => t + s,
                None => s,
            });
        }
    }
}

fn gradients_finite(model: &SceneModel, grads: &Gradients) -> bool {
    let mut check = GradientCheck { grads, total: None };
    model.visit(&mut check);
    check.total.is_none_or(|t| t.into_scalar::<f32>().is_finite())
}

const MAX_ROLLBACKS: usize = 3;

/// The optimiser for `config`'s model: Adam with Burn's defaults for NeRF, and instant-ngp's
/// `β₂ = 0.99, ε = 1e-15` for the hash grid (whose rows see sparse, bursty gradients).
pub fn optimizer(config: &RunConfig) -> ModuleOptimizer {
    match config.model.kind {
        ModelKind::Ngp => AdamConfig::new().with_beta_2(0.99).with_epsilon(1e-15).init(),
        _ => AdamConfig::new().init(),
    }
}

/// Fits `config`'s NeRF to `train`, validating on `val`; starts from `resume` or afresh.
pub fn fit_scene(
    config: &RunConfig,
    train: &SceneSplit,
    val: Option<&SceneSplit>,
    device: &Device,
    resume: Option<TrainState>,
    observer: &mut dyn FnMut(SceneEvent<'_>),
) -> Result<SceneFit, FitError> {
    if train.frames.is_empty() {
        return Err(FitError::EmptyImage);
    }
    let train_device = device.clone().autodiff();
    let mut state = resume.unwrap_or_else(|| TrainState::new(config, train, device));
    let params = state.model.num_params();
    let mut good = state.clone();
    let mut rollbacks = 0;
    let t = &config.train;
    let batch_size = t.batch_size.max(1);
    let random_background = config.data.background == Background::Random;
    let (mut train_seconds, mut eval_seconds) = (0.0, 0.0);
    let mut rays_done = 0usize;
    let mut last_psnr = f64::NAN;
    let mut stop = StopReason::Steps;
    let mut next_eval = 0;
    let mut samples_done = 0usize;
    while state.step < t.steps {
        let started = Instant::now();
        let step = state.step;
        let crop = if step < t.precrop_steps { t.precrop_fraction } else { 1.0 };
        let ngp = &config.model.ngp;
        if let Some(m) = state.model.ngp_mut() {
            if step % ngp.grid_update_every.max(1) == 0 {
                m.update_occupancy(&mut state.rng, ngp.grid_warmup, ngp.grid_fraction);
            }
        }
        let cpu = train.sample_rays(&mut state.rng, batch_size, BatchOptions { crop_fraction: crop, random_background });
        let lr = t.learning_rate(step) * state.lr_scale;
        // Early termination costs a gradient-free density pass: run it while it pays (it culled
        // ≥ 20 % of the samples the last time) and probe every 8 steps otherwise.
        let early_stop = state.culled >= 0.2 || step % 8 == 0;
        let appearance = if step < config.model.wild.transient_warmup { Appearance::PerImageStatic } else { Appearance::PerImage };
        let out = state.model.forward(&cpu, &train_device, ngp.sample_budget, early_stop, Some(&mut state.rng), &appearance);
        if early_stop {
            state.culled = 1.0 - out.samples as f64 / out.marched.max(1) as f64;
        }
        samples_done += out.samples;
        let target = Tensor::<2>::from_data(TensorData::new(cpu.colors[..out.rays * 3].to_vec(), [out.rays, 3]), &train_device);
        let fine_mse = (out.render.rgb.clone() - target.clone()).powf_scalar(2.0).mean();
        let out_rays = out.rays;
        let loss = out.loss(target);
        let raw_grads = loss.backward();
        let loss_value = f64::from(loss.into_scalar::<f32>());
        let problem = if !loss_value.is_finite() {
            Some(format!("the loss is {loss_value}"))
        } else if !gradients_finite(&state.model, &raw_grads) {
            Some("a gradient is not finite".to_owned())
        } else {
            None
        };
        if let Some(reason) = problem {
            if config.train.divergence == DivergencePolicy::Rollback && rollbacks < MAX_ROLLBACKS {
                rollbacks += 1;
                let lr_scale = good.lr_scale * 0.5;
                state = TrainState { lr_scale, ..good.clone() };
                good.lr_scale = lr_scale;
                observer(SceneEvent::Rollback { at_step: step + 1, to_step: state.step, lr_scale, reason });
                continue;
            }
            return Err(FitError::Diverged { step: step + 1, reason, lr });
        }
        let grads = GradientsParams::from_grads(raw_grads, &state.model);
        state.model = state.optim.step(lr, state.model, grads);
        state.step += 1;
        let psnr_value = psnr_from_mse(f64::from(fine_mse.into_scalar::<f32>()));
        last_psnr = psnr_value;
        train_seconds += started.elapsed().as_secs_f64();
        rays_done += out_rays;
        let done = state.step;
        let last = done == t.steps || (t.max_seconds > 0.0 && train_seconds >= t.max_seconds);
        if last && done < t.steps {
            stop = StopReason::MaxSeconds;
        }
        let validating = val.is_some() && (config.eval.due(done, train_seconds, &mut next_eval) || last);
        let (val_psnr, val_ssim) = match val {
            Some(v) if validating => {
                let e = Instant::now();
                let (p, s) = validate(&state.model, v, config.eval.val_images, &config.eval, device);
                eval_seconds += e.elapsed().as_secs_f64();
                (Some(p), s)
            }
            _ => (None, None),
        };
        if validating || done % t.log_every == 0 || done == 1 || last {
            observer(SceneEvent::Step(StepReport {
                step: done,
                total_steps: t.steps,
                elapsed_s: train_seconds,
                loss: loss_value,
                psnr: psnr_value,
                lr,
                val_psnr,
                val_ssim,
                samples_per_s: rays_done as f64 / train_seconds.max(1e-9),
            }));
        }
        if !last && t.checkpoint_every > 0 && done % t.checkpoint_every == 0 {
            observer(SceneEvent::Checkpoint(&state));
            good = state.clone();
        }
        if last {
            break;
        }
    }
    observer(SceneEvent::Checkpoint(&state));
    let e = Instant::now();
    let (final_psnr, final_ssim) = match val {
        Some(v) => validate(&state.model, v, config.eval.val_images, &config.eval, device),
        None => (last_psnr, None),
    };
    eval_seconds += e.elapsed().as_secs_f64();
    Ok(SceneFit {
        state,
        train_seconds,
        eval_seconds,
        final_psnr,
        final_ssim,
        params,
        rays_per_s: rays_done as f64 / train_seconds.max(1e-9),
        samples_per_ray: samples_done as f64 / rays_done.max(1) as f64,
        stop,
    })
}
