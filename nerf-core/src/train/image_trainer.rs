//! Fits a [`CoordinateField`] to one image: `(x, y) ↦ (r, g, b)` by Adam on the MSE.
//!
//! The fitter prints nothing: it reports progress as [`ImageEvent`] values to an observer, and
//! returns a typed [`ImageFit`]. Pixel batches are drawn on the CPU from the config's seed. The
//! divergence guard checks the loss and every gradient after each backward pass and stops or
//! rolls back as `train.divergence` says (`train/divergence.rs`), as the scene trainer does.

use std::ops::ControlFlow;
use std::time::Instant;

use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use nerf_data::ImageData;

use nerf_data::Rng;

use crate::config::{Holdout, RunConfig};
use crate::eval::baseline::constant_image_psnr;
use crate::eval::image_render::{image_quality, psnr_on, render_image};
use crate::eval::metrics::psnr_from_mse;
use crate::field::coordinate_field::{CoordinateField, CoordinateFieldConfig};
use crate::train::divergence::{DivergenceGuard, GoodState, divergence};
use crate::train::report::{FitError, StepReport, StopReason};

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
    let mut model = model_config.init(&train_device);
    let params = model.num_params();
    let mut optim = AdamConfig::new().init();
    let mut rng = Rng::new(config.seed, 0x0062_6174_6368); // stream "batch"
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
    let full_x = Tensor::<2>::from_data(TensorData::new(coords.clone(), [n, 2]), &train_device);
    let full_y = Tensor::<2>::from_data(TensorData::new(colors.clone(), [n, 3]), &train_device);

    let t = &config.train;
    let mut train_seconds = 0.0;
    let mut eval_seconds = 0.0;
    let mut steps_done = 0;
    let mut stop = StopReason::Steps;
    let mut next_eval = 0;
    // The divergence guard's last good state: the last checkpoint, or the start.
    let mut guard = DivergenceGuard::new(t.divergence);
    let mut lr_scale = 1.0;
    let mut good = GoodState { model: model.clone(), optim: optim.clone(), rng: rng.clone(), step: 0, lr_scale };
    while steps_done < t.steps {
        let step = steps_done;
        let started = Instant::now();
        let (x, y) = if full_batch {
            (full_x.clone(), full_y.clone())
        } else {
            let mut xs = Vec::with_capacity(batch * 2);
            let mut ys = Vec::with_capacity(batch * 3);
            for _ in 0..batch {
                let i = rng.below(n);
                xs.extend_from_slice(&coords[i * 2..i * 2 + 2]);
                ys.extend_from_slice(&colors[i * 3..i * 3 + 3]);
            }
            (
                Tensor::<2>::from_data(TensorData::new(xs, [batch, 2]), &train_device),
                Tensor::<2>::from_data(TensorData::new(ys, [batch, 3]), &train_device),
            )
        };
        let lr = config.train.learning_rate(step) * lr_scale;
        let pred = model.forward(x); // [batch, 3]
        let loss = (pred - y).powf_scalar(2.0).mean(); // [1]
        let raw_grads = loss.backward();
        let loss_value = f64::from(loss.into_scalar::<f32>());
        if let Some(reason) = divergence(loss_value, &model, Some(&raw_grads)) {
            lr_scale = guard.roll_back(reason.clone(), step + 1, lr, good.lr_scale)?;
            good.lr_scale = lr_scale;
            (model, optim, rng, steps_done) = (good.model.clone(), good.optim.clone(), good.rng.clone(), good.step);
            let event = ImageEvent::Rollback { at_step: step + 1, to_step: steps_done, lr_scale, reason };
            if observer(event).is_break() {
                return Err(FitError::Stopped { step });
            }
            continue;
        }
        let grads = GradientsParams::from_grads(raw_grads, &model);
        model = optim.step(lr, model, grads);
        train_seconds += started.elapsed().as_secs_f64();
        steps_done = step + 1;

        let last = steps_done == t.steps || (t.max_seconds > 0.0 && train_seconds >= t.max_seconds);
        if last && steps_done < t.steps {
            stop = StopReason::MaxSeconds;
        }
        let validate = config.eval.due(steps_done, train_seconds, &mut next_eval) || last;
        let (val_psnr, val_ssim) = if validate {
            let eval_start = Instant::now();
            let render = render_image(&model.valid(), target.width, target.height, &device.clone());
            let p = psnr_on(&render, target, &val_idx);
            let s = image_quality(&render, target).1;
            eval_seconds += eval_start.elapsed().as_secs_f64();
            (Some(p), s)
        } else {
            (None, None)
        };
        if validate || steps_done % t.log_every == 0 || steps_done == 1 {
            let report = ImageEvent::Step(StepReport {
                step: steps_done,
                total_steps: t.steps,
                elapsed_s: train_seconds,
                loss: loss_value,
                psnr: psnr_from_mse(loss_value),
                lr,
                val_psnr,
                val_ssim,
                samples_per_s: (steps_done * batch) as f64 / train_seconds.max(1e-9),
            });
            if observer(report).is_break() {
                return Err(FitError::Stopped { step: steps_done });
            }
        }
        if t.checkpoint_every > 0 && steps_done % t.checkpoint_every == 0 && !last {
            if observer(ImageEvent::Checkpoint { step: steps_done, model: &model }).is_break() {
                return Err(FitError::Stopped { step: steps_done });
            }
            good =
                GoodState { model: model.clone(), optim: optim.clone(), rng: rng.clone(), step: steps_done, lr_scale };
        }
        if last {
            break;
        }
    }
    if observer(ImageEvent::Checkpoint { step: steps_done, model: &model }).is_break() {
        return Err(FitError::Stopped { step: steps_done });
    }
    let eval_start = Instant::now();
    let render = render_image(&model.valid(), target.width, target.height, device);
    let final_ssim = image_quality(&render, target).1;
    let final_psnr = psnr_on(&render, target, &val_idx);
    let train_psnr = psnr_on(&render, target, &train_idx);
    eval_seconds += eval_start.elapsed().as_secs_f64();
    Ok(ImageFit {
        params,
        samples_per_s: (steps_done * batch) as f64 / train_seconds.max(1e-9),
        model,
        render,
        steps: steps_done,
        train_seconds,
        eval_seconds,
        final_psnr,
        baseline_psnr: constant_image_psnr(target, &val_idx),
        train_psnr,
        train_pixels: train_idx.len(),
        val_pixels: val_idx.len(),
        final_ssim,
        stop,
        rollbacks: guard.rollbacks,
    })
}
