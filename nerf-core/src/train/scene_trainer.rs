//! Fits a [`SceneModel`] to a posed scene: random ray batches → the model's `before_step`
//! hook (NGP updates its occupancy grid and picks the step's forward options) → render →
//! the model's loss → Adam per parameter group, with NeRF's exponential learning-rate decay
//! and an optional central precrop for the first steps; a [`TrainTask`] of the one training
//! loop (`train/training_loop.rs`: validation, checkpoints, the divergence guard).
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
use crate::models::method::ParamGroup;
use crate::models::scene_model::{SceneModel, SceneModelConfig};
use crate::render::losses::mse;
use crate::train::divergence::divergence;
use crate::train::optimizer::{optimizer, step_groups};
use crate::train::report::{FitError, StepReport, StopReason};
use crate::train::training_loop::{StepOutcome, TrainTask, impl_loop_state, train_loop};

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
    /// Seconds of training (validation excluded) before this state, over every attempt of the
    /// run: the clock of `train.lr_decay_seconds`.
    pub train_seconds: f64,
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
            train_seconds: 0.0,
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
    state.model.prepare(config, train);
    if let Some(images) = state.model.latent_images().filter(|n| *n != train.frames.len()) {
        return Err(FitError::SceneMismatch(format!(
            "the model has NeRF-W latents for {images} training images but {} has {}; resume with the same scene",
            train.source.display(),
            train.frames.len()
        )));
    }
    let params = state.model.num_params();
    let mut task = SceneTask {
        config,
        train,
        val,
        device,
        groups: state.model.param_groups(config),
        train_device,
        batch_options: BatchOptions {
            crop_fraction: 1.0,
            random_background: config.data.background == Background::Random,
        },
        samples: 0,
        rays: 0,
        reported: (0, 0),
        empty_steps: 0,
        clock: state.train_seconds,
        observer,
    };
    let (state, run) = train_loop(&config.train, &config.eval, &mut task, state)?;
    // The loop validated the last step it trained; a resume with no step left (its final
    // validation was cut short) validates here.
    let e = Instant::now();
    let (final_psnr, final_ssim) = match (val, run.last_validation) {
        (Some(_), Some(scores)) => scores,
        (Some(v), None) => validate(&state.model, v, config.eval.val_images, &config.eval, device),
        (None, _) => (run.last_psnr, None),
    };
    let eval_seconds = run.eval_seconds + e.elapsed().as_secs_f64();
    Ok(SceneFit {
        state,
        train_seconds: run.train_seconds,
        eval_seconds,
        final_psnr,
        final_ssim,
        baseline_psnr: val.map(|v| constant_scene_psnr(v, &config.eval)),
        rollbacks: run.rollbacks,
        params,
        rays_per_s: run.throughput(),
        samples_per_ray: task.samples as f64 / run.work.max(1) as f64,
        stop: run.stop,
    })
}

impl_loop_state!(TrainState, train_seconds);

/// The scene fit as a [`TrainTask`]: a batch of random rays, the model's hooks, forward and
/// loss, Adam per parameter group.
struct SceneTask<'a> {
    config: &'a RunConfig,
    train: &'a SceneSplit,
    val: Option<&'a SceneSplit>,
    /// The plain device (validation renders).
    device: &'a Device,
    groups: Vec<ParamGroup>,
    train_device: Device,
    batch_options: BatchOptions,
    /// Field evaluations with gradients, over the applied steps.
    samples: usize,
    /// Rays of the applied steps.
    rays: usize,
    /// `samples` and `rays` at the last report.
    reported: (usize, usize),
    /// Steps in a row whose rays took no sample.
    empty_steps: usize,
    /// The run's training seconds before the step under way (see [`TrainTask::clock`]).
    clock: f64,
    observer: &'a mut dyn FnMut(SceneEvent<'_>) -> ControlFlow<()>,
}

impl TrainTask for SceneTask<'_> {
    type State = TrainState;

    fn step(&mut self, mut state: TrainState) -> Result<(TrainState, StepOutcome), FitError> {
        let t = &self.config.train;
        let step = state.step;
        let crop_fraction = if step < t.precrop_steps { t.precrop_fraction } else { 1.0 };
        let options = state.model.before_step(step, self.config, &mut state.rng);
        let batch = BatchOptions { crop_fraction, ..self.batch_options };
        let cpu = self.train.sample_rays(&mut state.rng, t.batch_size.max(1), batch);
        let lr = t.learning_rate_at(step, state.lr_horizon, self.clock) * state.lr_scale;
        let device = &self.train_device;
        let out = state.model.forward(&cpu, device, &options, Some(&mut state.rng));
        state.model.after_forward(&options, &out);
        let target =
            Tensor::<2>::from_data(TensorData::new(cpu.colors[..out.rays * 3].to_vec(), [out.rays, 3]), device);
        let fine_mse = mse(out.render.rgb.clone(), target.clone());
        let loss = state.model.loss(&out, target);
        // No ray took a sample: the loss does not depend on a parameter. Such a step counts, is
        // logged and validated, but changes nothing (Adam's moments included); a run that keeps
        // doing it is refused.
        let raw_grads = if loss.is_tracked() {
            self.empty_steps = 0;
            Some(loss.backward())
        } else {
            self.empty_steps += 1;
            if step == 0 || self.empty_steps >= MAX_EMPTY_STEPS {
                return Err(FitError::NoSamples { step: step + 1, steps: self.empty_steps });
            }
            None
        };
        let loss_value = f64::from(loss.into_scalar::<f32>());
        if let Some(reason) = divergence(loss_value, &state.model, raw_grads.as_ref()) {
            return Ok((state, StepOutcome::Diverged { reason, lr }));
        }
        self.samples += out.samples;
        self.rays += out.rays;
        if let Some(raw_grads) = raw_grads {
            let model = state.model;
            state.model = step_groups(&mut state.optim, model, raw_grads, &self.groups, lr, step, state.lr_scale);
        }
        state.step += 1;
        let psnr = psnr_from_mse(f64::from(fine_mse.into_scalar::<f32>()));
        Ok((state, StepOutcome::Done { loss: loss_value, psnr, lr, work: out.rays }))
    }

    fn validates(&self) -> bool {
        self.val.is_some()
    }

    fn validate(&mut self, state: &TrainState) -> (f64, Option<f64>) {
        let c = self.config;
        match self.val {
            Some(v) => validate(&state.model, v, c.eval.val_images, &c.eval, self.device),
            None => (f64::NAN, None),
        }
    }

    fn weights(&mut self, state: &TrainState) -> ControlFlow<()> {
        (self.observer)(SceneEvent::Weights { step: state.step, model: &state.model })
    }

    fn report(&mut self, mut report: StepReport) -> ControlFlow<()> {
        let (samples, rays) = (self.samples - self.reported.0, self.rays - self.reported.1);
        report.samples_per_ray = (rays > 0).then(|| samples as f64 / rays as f64);
        self.reported = (self.samples, self.rays);
        (self.observer)(SceneEvent::Step(report))
    }

    fn checkpoint(&mut self, state: &TrainState) -> ControlFlow<()> {
        (self.observer)(SceneEvent::Checkpoint(state))
    }

    fn rollback(&mut self, at_step: usize, to_step: usize, lr_scale: f64, reason: String) -> ControlFlow<()> {
        (self.observer)(SceneEvent::Rollback { at_step, to_step, lr_scale, reason })
    }

    fn clock(&mut self, train_seconds: f64) {
        self.clock = train_seconds;
    }
}
