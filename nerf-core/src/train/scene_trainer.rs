//! Fits a [`SceneModel`] to a posed scene: random ray batches → the model's `before_step`
//! hook (NGP updates its occupancy grid and picks the step's forward options) → render →
//! the model's loss → Adam, with NeRF's exponential learning-rate decay, an optional central
//! precrop for the first steps, periodic validation, checkpoints and a divergence guard.
//! The trainer knows no model's internals: what differs between NeRF, NGP and the MPI lives
//! in their hooks, outputs and losses.
//!
//! Like the image fitter it prints nothing: progress, checkpoints and rollbacks are reported
//! as [`SceneEvent`] values. Batches and jitter are drawn from one CPU [`Rng`] whose state is
//! part of every checkpoint, so a resumed run continues the same random stream.

use std::ops::ControlFlow;
use std::time::Instant;

use burn::module::Module;
use burn::optim::ModuleOptimizer;
use burn::prelude::*;
use nerf_data::{Background, BatchOptions, Rng, SceneSplit};

use crate::config::RunConfig;
use crate::eval::baseline::constant_scene_psnr;
use crate::eval::frame_score::validate;
use crate::eval::metrics::psnr_from_mse;
use crate::models::scene_model::{SceneModel, SceneModelConfig};
use crate::render::losses::mse;
use crate::train::divergence::{DivergenceGuard, divergence};
use crate::train::optimizer::{optimizer, step_groups};
use crate::train::report::{FitError, StepReport, StopReason};

/// Steps in a row with no sample on any ray before the fit gives up ([`FitError::NoSamples`]).
pub const MAX_EMPTY_STEPS: usize = 20;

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
    /// Steps over which the learning rate decays, fixed when the run starts
    /// ([`TrainSection::lr_horizon`](crate::config::TrainSection::lr_horizon)): a resume that
    /// extends `train.steps` keeps it, unless it sets `train.lr_decay_steps`.
    pub lr_horizon: usize,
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
            lr_horizon: config.train.lr_horizon(),
        }
    }
}

/// What the scene fitter reports. The observer returns `ControlFlow::Break` to stop the fit
/// (then [`fit_scene`] returns [`FitError::Stopped`]).
#[derive(Debug)]
pub enum SceneEvent<'a> {
    Step(StepReport),
    /// The model after each optimizer step (`step` steps done), before validation: for live
    /// viewers, which may keep a snapshot (`model.valid()` shares the tensors and copies
    /// nothing). An observer must not change training from here, and cannot: the model is
    /// borrowed immutably, and the trainer's random stream is not lent out.
    Weights {
        step: usize,
        model: &'a SceneModel,
    },
    /// A checkpoint is due (every `train.checkpoint_every` steps and at the end).
    Checkpoint(&'a TrainState),
    /// Training went back to the state at `to_step` with a lower learning rate.
    Rollback {
        at_step: usize,
        to_step: usize,
        lr_scale: f64,
        reason: String,
    },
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
    /// PSNR of the best constant image on the validation pixels
    /// ([`crate::eval::constant_scene_psnr`]), when there is a val split.
    pub baseline_psnr: Option<f64>,
    /// Divergence-guard rollbacks in this call (`train.divergence = "rollback"`).
    pub rollbacks: usize,
    pub params: usize,
    pub rays_per_s: f64,
    /// Field evaluations (with gradients) per training ray, over this call's steps (since the
    /// resume, for a resumed run).
    pub samples_per_ray: f64,
    pub stop: StopReason,
}

/// Fits `config`'s scene model to `train`, validating on `val`; starts from `resume` or afresh.
pub fn fit_scene(
    config: &RunConfig,
    train: &SceneSplit,
    val: Option<&SceneSplit>,
    device: &Device,
    resume: Option<TrainState>,
    observer: &mut dyn FnMut(SceneEvent<'_>) -> ControlFlow<()>,
) -> Result<SceneFit, FitError> {
    if train.frames.is_empty() {
        return Err(FitError::EmptyImage);
    }
    let train_device = device.clone().autodiff();
    let mut state = resume.unwrap_or_else(|| TrainState::new(config, train, device));
    if let Some(images) = state.model.latent_images().filter(|n| *n != train.frames.len()) {
        return Err(FitError::SceneMismatch(format!(
            "the model has NeRF-W latents for {images} training images but {} has {}; resume with the same scene",
            train.source.display(),
            train.frames.len()
        )));
    }
    let params = state.model.num_params();
    let groups = state.model.param_groups(config);
    let mut good = state.clone();
    let mut guard = DivergenceGuard::new(config.train.divergence);
    let t = &config.train;
    let batch_size = t.batch_size.max(1);
    let random_background = config.data.background == Background::Random;
    let (mut train_seconds, mut eval_seconds) = (0.0, 0.0);
    let mut rays_done = 0usize;
    let mut last_psnr = f64::NAN;
    let mut stop = StopReason::Steps;
    let mut next_eval = 0;
    let mut samples_done = 0usize;
    let mut empty_steps = 0usize;
    while state.step < t.steps {
        let started = Instant::now();
        let step = state.step;
        let crop = if step < t.precrop_steps { t.precrop_fraction } else { 1.0 };
        let options = state.model.before_step(step, config, &mut state.rng);
        let cpu =
            train.sample_rays(&mut state.rng, batch_size, BatchOptions { crop_fraction: crop, random_background });
        let lr = t.learning_rate_over(step, state.lr_horizon) * state.lr_scale;
        let out = state.model.forward(&cpu, &train_device, &options, Some(&mut state.rng));
        state.model.after_forward(&options, &out);
        samples_done += out.samples;
        let target =
            Tensor::<2>::from_data(TensorData::new(cpu.colors[..out.rays * 3].to_vec(), [out.rays, 3]), &train_device);
        let fine_mse = mse(out.render.rgb.clone(), target.clone());
        let out_rays = out.rays;
        let loss = state.model.loss(&out, target);
        // No ray took a sample: the loss does not depend on a parameter. Such a step counts, is
        // logged and validated, but changes nothing (Adam's moments included); a run that keeps
        // doing it is refused.
        let raw_grads = if loss.is_tracked() {
            empty_steps = 0;
            Some(loss.backward())
        } else {
            empty_steps += 1;
            if step == 0 || empty_steps >= MAX_EMPTY_STEPS {
                return Err(FitError::NoSamples { step: step + 1, steps: empty_steps });
            }
            None
        };
        let loss_value = f64::from(loss.into_scalar::<f32>());
        if let Some(reason) = divergence(loss_value, &state.model, raw_grads.as_ref()) {
            let lr_scale = guard.roll_back(reason.clone(), step + 1, lr, good.lr_scale)?;
            state = TrainState { lr_scale, ..good.clone() };
            good.lr_scale = lr_scale;
            if observer(SceneEvent::Rollback { at_step: step + 1, to_step: state.step, lr_scale, reason }).is_break() {
                return Err(FitError::Stopped { step });
            }
            continue;
        }
        if let Some(raw_grads) = raw_grads {
            let model = state.model;
            state.model = step_groups(&mut state.optim, model, raw_grads, &groups, lr, step, state.lr_scale);
        }
        state.step += 1;
        let psnr_value = psnr_from_mse(f64::from(fine_mse.into_scalar::<f32>()));
        last_psnr = psnr_value;
        train_seconds += started.elapsed().as_secs_f64();
        rays_done += out_rays;
        let done = state.step;
        if observer(SceneEvent::Weights { step: done, model: &state.model }).is_break() {
            return Err(FitError::Stopped { step: done });
        }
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
        if validating || done.is_multiple_of(t.log_every) || done == 1 || last {
            let report = SceneEvent::Step(StepReport {
                step: done,
                total_steps: t.steps,
                elapsed_s: train_seconds,
                loss: loss_value,
                psnr: psnr_value,
                lr,
                val_psnr,
                val_ssim,
                samples_per_s: rays_done as f64 / train_seconds.max(1e-9),
            });
            if observer(report).is_break() {
                return Err(FitError::Stopped { step: done });
            }
        }
        if !last && t.checkpoint_every > 0 && done.is_multiple_of(t.checkpoint_every) {
            if observer(SceneEvent::Checkpoint(&state)).is_break() {
                return Err(FitError::Stopped { step: done });
            }
            good = state.clone();
        }
        if last {
            break;
        }
    }
    if observer(SceneEvent::Checkpoint(&state)).is_break() {
        return Err(FitError::Stopped { step: state.step });
    }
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
        baseline_psnr: val.map(|v| constant_scene_psnr(v, &config.eval)),
        rollbacks: guard.rollbacks,
        params,
        rays_per_s: rays_done as f64 / train_seconds.max(1e-9),
        samples_per_ray: samples_done as f64 / rays_done.max(1) as f64,
        stop,
    })
}
