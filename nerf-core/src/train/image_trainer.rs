//! Fits a [`CoordinateField`] to one image: `(x, y) ↦ (r, g, b)` by Adam on the MSE.
//!
//! The fitter prints nothing: it reports progress as [`ImageEvent`] values to an observer, and
//! returns a typed [`ImageFit`]. Pixel batches are drawn on the CPU from the config's seed. It
//! is a [`TrainTask`] of the one training loop (`train/training_loop.rs`), which runs the
//! divergence guard, validation, reports and checkpoints as for every trainer.

use std::ops::ControlFlow;
use std::time::Instant;

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use nerf_data::ImageData;

use nerf_data::Rng;

use crate::config::{Holdout, RunConfig};
use crate::eval::baseline::constant_image_psnr;
use crate::eval::image_render::{image_quality, psnr_on, render_image};
use crate::eval::metrics::psnr_from_mse;
use crate::field::coordinate_field::{CoordinateField, CoordinateFieldConfig};
use crate::train::divergence::divergence;
use crate::train::report::{FitError, StepReport, StopReason};
use crate::train::training_loop::{StepOutcome, StepState, TrainTask, train_loop};

/// What the fitter reports while it runs. The observer returns `ControlFlow::Break` to stop
/// the fit (then [`fit_image`] returns [`FitError::Stopped`]).
#[derive(Debug)]
pub enum ImageEvent<'a> {
    /// A logged step (every `train.log_every` steps, validation steps, and the last step).
    Step(StepReport),
    /// A checkpoint is due (every `train.checkpoint_every` steps and at the end).
    Checkpoint { step: usize, model: &'a CoordinateField },
    /// Training went back to the state at `to_step` with a lower learning rate
    /// (`train.divergence = "rollback"`).
    Rollback { at_step: usize, to_step: usize, lr_scale: f64, reason: String },
}

/// The result of a fit.
#[derive(Debug)]
pub struct ImageFit {
    pub model: CoordinateField,
    /// The final reconstruction (float; save it as 8-bit PNG).
    pub render: ImageData,
    pub steps: usize,
    pub train_seconds: f64,
    pub eval_seconds: f64,
    /// PSNR (dB) of the 8-bit round-tripped render on the validation pixels.
    pub final_psnr: f64,
    /// PSNR (dB) of the best constant image on the validation pixels
    /// ([`crate::eval::constant_image_psnr`]): what a fit that learned nothing scores.
    pub baseline_psnr: f64,
    /// PSNR (dB) of the 8-bit render on the training pixels.
    pub train_psnr: f64,
    /// Pixels trained on / validated on.
    pub train_pixels: usize,
    pub val_pixels: usize,
    /// SSIM of the whole 8-bit render (None if the image is under 11×11).
    pub final_ssim: Option<f64>,
    pub params: usize,
    pub samples_per_s: f64,
    pub stop: StopReason,
    /// Divergence-guard rollbacks (`train.divergence = "rollback"`).
    pub rollbacks: usize,
}

/// Fits the field `config` describes to `target` on `device` (a plain device; the fitter
/// enables autodiff itself), reporting to `observer`.
pub fn fit_image(
    config: &RunConfig,
    target: &ImageData,
    device: &Device,
    observer: &mut dyn FnMut(ImageEvent<'_>) -> ControlFlow<()>,
) -> Result<ImageFit, FitError> {
    if target.is_empty() {
        return Err(FitError::EmptyImage);
    }
    let train_device = device.clone().autodiff();
    let model_config = CoordinateFieldConfig::from_run(config, 2, 3);
    let model = model_config.init(&train_device);
    let params = model.num_params();
    let rng = Rng::new(config.seed, 0x0062_6174_6368); // stream "batch"
    let all_coords = target.coordinates();
    let (mut train_idx, mut val_idx) = (Vec::new(), Vec::new());
    for row in 0..target.height {
        for col in 0..target.width {
            let i = row * target.width + col;
            if config.data.holdout.is_train(row, col) {
                train_idx.push(i);
            }
            if config.data.holdout == Holdout::None || !config.data.holdout.is_train(row, col) {
                val_idx.push(i);
            }
        }
    }
    if train_idx.is_empty() || val_idx.is_empty() {
        return Err(FitError::EmptyImage);
    }
    let coords: Vec<f32> = train_idx.iter().flat_map(|&i| [all_coords[i * 2], all_coords[i * 2 + 1]]).collect();
    let colors: Vec<f32> = train_idx.iter().flat_map(|&i| target.pixels[i * 3..i * 3 + 3].iter().copied()).collect();
    let n = train_idx.len();
    let full_batch = config.train.batch_size == 0 || config.train.batch_size >= n;
    let batch = if full_batch { n } else { config.train.batch_size };
    let full = full_batch.then(|| {
        let x = Tensor::<2>::from_data(TensorData::new(coords.clone(), [n, 2]), &train_device);
        (x, Tensor::<2>::from_data(TensorData::new(colors.clone(), [n, 3]), &train_device))
    });

    let state = StepState { model, optim: AdamConfig::new().init(), rng, step: 0, lr_scale: 1.0 };
    let mut task = ImageTask {
        config,
        target,
        device,
        train_device,
        coords,
        colors,
        full,
        batch,
        val_idx: &val_idx,
        observer,
        render: None,
    };
    let (state, run) = train_loop(&config.train, &config.eval, &mut task, state)?;
    let (model, steps_done, mut eval_seconds) = (state.model, state.step, run.eval_seconds);
    let eval_start = Instant::now();
    // The loop validated the last step it trained: its render is the final one.
    let render = match (run.last_validation, task.render.take()) {
        (Some(_), Some(render)) => render,
        _ => render_image(&model.valid(), target.width, target.height, device),
    };
    let final_ssim = image_quality(&render, target).1;
    let final_psnr = psnr_on(&render, target, &val_idx);
    let train_psnr = psnr_on(&render, target, &train_idx);
    eval_seconds += eval_start.elapsed().as_secs_f64();
    Ok(ImageFit {
        params,
        samples_per_s: run.throughput(),
        model,
        render,
        steps: steps_done,
        train_seconds: run.train_seconds,
        eval_seconds,
        final_psnr,
        baseline_psnr: constant_image_psnr(target, &val_idx),
        train_psnr,
        train_pixels: train_idx.len(),
        val_pixels: val_idx.len(),
        final_ssim,
        stop: run.stop,
        rollbacks: run.rollbacks,
    })
}

/// The image fit as a [`TrainTask`]: pixel batches (or every training pixel), the MSE, Adam.
struct ImageTask<'a> {
    config: &'a RunConfig,
    target: &'a ImageData,
    /// The plain device (validation renders).
    device: &'a Device,
    train_device: Device,
    /// Training pixels' coordinates `[n · 2]` and colours `[n · 3]`.
    coords: Vec<f32>,
    colors: Vec<f32>,
    /// Every training pixel as tensors, when each step takes them all.
    full: Option<(Tensor<2>, Tensor<2>)>,
    batch: usize,
    val_idx: &'a [usize],
    observer: &'a mut dyn FnMut(ImageEvent<'_>) -> ControlFlow<()>,
    /// The render of the latest validation.
    render: Option<ImageData>,
}

impl TrainTask for ImageTask<'_> {
    type State = StepState<CoordinateField, ModuleOptimizer>;

    fn step(&mut self, mut s: Self::State) -> Result<(Self::State, StepOutcome), FitError> {
        let (x, y) = match &self.full {
            Some((x, y)) => (x.clone(), y.clone()),
            None => {
                let n = self.coords.len() / 2;
                let mut xs = Vec::with_capacity(self.batch * 2);
                let mut ys = Vec::with_capacity(self.batch * 3);
                for _ in 0..self.batch {
                    let i = s.rng.below(n);
                    xs.extend_from_slice(&self.coords[i * 2..i * 2 + 2]);
                    ys.extend_from_slice(&self.colors[i * 3..i * 3 + 3]);
                }
                (
                    Tensor::<2>::from_data(TensorData::new(xs, [self.batch, 2]), &self.train_device),
                    Tensor::<2>::from_data(TensorData::new(ys, [self.batch, 3]), &self.train_device),
                )
            }
        };
        let lr = self.config.train.learning_rate(s.step) * s.lr_scale;
        let pred = s.model.forward(x); // [batch, 3]
        let loss = (pred - y).powf_scalar(2.0).mean(); // [1]
        let raw_grads = loss.backward();
        let loss_value = f64::from(loss.into_scalar::<f32>());
        if let Some(reason) = divergence(loss_value, &s.model, Some(&raw_grads)) {
            return Ok((s, StepOutcome::Diverged { reason, lr }));
        }
        let grads = GradientsParams::from_grads(raw_grads, &s.model);
        s.model = s.optim.step(lr, s.model, grads);
        s.step += 1;
        Ok((s, StepOutcome::Done { loss: loss_value, psnr: psnr_from_mse(loss_value), lr, work: self.batch }))
    }

    fn validates(&self) -> bool {
        true
    }

    fn validate(&mut self, s: &Self::State) -> (f64, Option<f64>) {
        let (w, h) = (self.target.width, self.target.height);
        let render = render_image(&s.model.valid(), w, h, self.device);
        let scores = (psnr_on(&render, self.target, self.val_idx), image_quality(&render, self.target).1);
        self.render = Some(render);
        scores
    }

    fn report(&mut self, report: StepReport) -> ControlFlow<()> {
        (self.observer)(ImageEvent::Step(report))
    }

    fn checkpoint(&mut self, s: &Self::State) -> ControlFlow<()> {
        (self.observer)(ImageEvent::Checkpoint { step: s.step, model: &s.model })
    }

    fn rollback(&mut self, at_step: usize, to_step: usize, lr_scale: f64, reason: String) -> ControlFlow<()> {
        (self.observer)(ImageEvent::Rollback { at_step, to_step, lr_scale, reason })
    }
}
