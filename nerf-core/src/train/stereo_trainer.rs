//! Training Stereo Magnification's network on one posed scene (`nerf-cli stereo`).
//!
//! Each step draws a triplet from the training split: a reference image `i`, a source `j` and
//! a target `k` among the `model.mpi.net_neighbours` training cameras nearest to `i` (by
//! camera centre, `j ≠ k`). The network sees `i` and the plane-sweep volume of `j` and predicts
//! an MPI in camera `i`; `train.batch_size` random pixels of `k` are rendered from it (the
//! homography warp and the over operator of `model.kind = "mpi"`) and compared with `k`'s
//! colours. Adam on the network's weights; `train.lr`, `train.steps`, `train.max_seconds` and
//! `train.divergence` as for `fit`: it is a [`TrainTask`] of the one training loop.
//!
//! A held-out view is predicted from its two nearest training cameras (the nearer is the
//! reference) and scored like `eval` scores a fit. On one scene of 17 images this fits that
//! scene: it is not the paper's model trained on thousands of RealEstate10K clips, and it is
//! documented (README) as such.

use std::ops::ControlFlow;

use burn::optim::{AdamConfig, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use nerf_data::{Frame, ImageData, SceneSplit, camera_pixel_rays, camera_rays};

use crate::config::RunConfig;
use crate::eval::frame_render::FrameRender;
use crate::eval::frame_score::frame_quality;
use crate::eval::metrics::psnr_from_mse;
use crate::models::mpi::compositor::over_composite;
use crate::models::mpi::geometry::{MpiGeometry, plane_depths};
use crate::models::mpi::model::depth_range;
use crate::models::mpi::plane_sweep::plane_sweep_volume;
use crate::models::mpi::planes::sample_planes;
use crate::models::mpi::stereo_net::{MpiNet, MpiNetConfig};
use crate::render::volume::RenderOutput;
use crate::train::divergence::divergence;
use crate::train::report::{FitError, StepReport};
use crate::train::training_loop::{StepOutcome, StepState, TrainTask, train_loop};
use nerf_data::Rng;

/// A trained network and its held-out scores.
#[derive(Debug)]
pub struct StereoFit {
    pub net: MpiNet,
    pub config: MpiNetConfig,
    pub steps: usize,
    pub train_seconds: f64,
    pub params: usize,
    /// Per held-out view: name, render, PSNR, SSIM and the two training frames it used.
    pub views: Vec<StereoView>,
}

/// One held-out view predicted from two training images.
#[derive(Debug, Clone)]
pub struct StereoView {
    pub name: String,
    pub render: FrameRender,
    pub psnr: f64,
    pub ssim: Option<f64>,
    pub reference: usize,
    pub source: usize,
    /// PSNR of the reference image itself against the view: what copying the nearest
    /// training image scores (the floor a useful MPI must beat).
    pub copy_psnr: f64,
}

/// Training frames other than `i`, nearest camera centre first.
pub fn nearest_frames(frames: &[Frame], centre: [f32; 3], exclude: Option<usize>) -> Vec<usize> {
    let dist = |f: &Frame| {
        let c = f.camera.centre();
        (0..3).map(|a| (c[a] - centre[a]).powi(2)).sum::<f32>()
    };
    let mut order: Vec<usize> = (0..frames.len()).filter(|&j| Some(j) != exclude).collect();
    order.sort_by(|&a, &b| dist(&frames[a]).total_cmp(&dist(&frames[b])));
    order
}

/// The plane depths the network's MPIs use: `model.mpi.planes` over the range
/// `model.kind = "mpi"` uses (world rays here, so a plane at infinity is moved to 10⁶).
fn depths(config: &RunConfig, split: &SceneSplit) -> Vec<f32> {
    let (near, far) = depth_range(&config.model.mpi, split);
    plane_depths(near, far.min(1e6), config.model.mpi.planes)
}

/// The network input for reference frame `reference` and source frame `source`, padded right
/// and below to multiples of 4, and the MPI geometry of its prediction (camera `reference`,
/// world rays, texture = the padded image).
fn stereo_input(
    reference: &Frame,
    source: &Frame,
    depths: &[f32],
    background: [f32; 3],
    device: &Device,
) -> (Tensor<4>, MpiGeometry) {
    let (w, h) = (reference.image.width, reference.image.height);
    let (wp, hp) = (w.div_ceil(4) * 4, h.div_ceil(4) * 4);
    let d = depths.len();
    let psv = plane_sweep_volume(&reference.camera, &source.camera, &source.image, depths, background);
    let mut input = vec![0f32; (3 + 3 * d) * hp * wp];
    for row in 0..h {
        for col in 0..w {
            let c = reference.image.rgb(row * w + col, background);
            for ch in 0..3 {
                input[(ch * hp + row) * wp + col] = c[ch];
            }
            for k in 0..3 * d {
                input[((3 + k) * hp + row) * wp + col] = psv[(k * h + row) * w + col];
            }
        }
    }
    let cam = &reference.camera;
    let geometry = MpiGeometry {
        depths: depths.to_vec(),
        width: wp,
        height: hp,
        fx: cam.fx,
        fy: cam.fy,
        cx: cam.cx,
        cy: cam.cy,
        pose: cam.c2w,
        ndc: None,
    };
    (Tensor::from_data(TensorData::new(input, [1, 3 + 3 * d, hp, wp]), device), geometry)
}

/// Renders the rays of `target`'s pixels `pixels` (all when `None`) from the MPI the network
/// predicts for (`reference`, `source`).
// The three frames of a stereo view, and what to render of the third.
#[allow(clippy::too_many_arguments)]
fn render_view(
    net: &MpiNet,
    reference: &Frame,
    source: &Frame,
    target: &Frame,
    pixels: Option<&[usize]>,
    depths: &[f32],
    background: [f32; 3],
    device: &Device,
) -> RenderOutput {
    let (input, geometry) = stereo_input(reference, source, depths, background, device);
    let rgba = net.forward(input);
    let rays = match pixels {
        Some(p) => camera_pixel_rays(&target.camera, p, 0.0, 1.0, None, background),
        None => camera_rays(&target.camera, 0.0, 1.0, None, background),
    };
    let s = sample_planes(rgba, &geometry.samples(&rays), true, geometry.width * geometry.height);
    let n = rays.len();
    let bg = Tensor::<2>::from_data(TensorData::new(rays.background, [n, 3]), device);
    over_composite(s.rgb, s.alpha, s.t, bg)
}

/// Trains the network on `train` and scores it on `val`.
pub fn fit_stereo(
    config: &RunConfig,
    train: &SceneSplit,
    val: Option<&SceneSplit>,
    device: &Device,
    observer: &mut dyn FnMut(StepReport),
) -> Result<StereoFit, FitError> {
    if train.frames.len() < 3 {
        return Err(FitError::EmptyImage);
    }
    let m = &config.model.mpi;
    let net_config = MpiNetConfig { planes: m.planes, width: m.net_width, seed: config.seed };
    let train_device = device.clone().autodiff();
    let net = net_config.init(&train_device);
    let params = net.num_params();
    let rng = Rng::new(config.seed, 0x7374_6572); // stream "ster"
    let depths = depths(config, train);
    let neighbours = m.net_neighbours.clamp(2, train.frames.len() - 1);
    let state = StepState { model: net, optim: AdamConfig::new().init(), rng, step: 0, lr_scale: 1.0 };
    let mut task = StereoTask { config, train, depths: &depths, neighbours, train_device, observer };
    let (state, run) = train_loop(&config.train, &config.eval, &mut task, state)?;
    let (net, steps, seconds) = (state.model, state.step, run.train_seconds);
    let net = net.valid();
    let mut views = Vec::new();
    if let Some(v) = val {
        for (f, frame) in v.frames.iter().enumerate() {
            let near = nearest_frames(&train.frames, frame.camera.centre(), None);
            let (reference, source) = (near[0], near[1]);
            let out = render_view(
                &net,
                &train.frames[reference],
                &train.frames[source],
                frame,
                None,
                &depths,
                v.background,
                device,
            );
            let values = |t: Tensor<2>| -> Vec<f32> { t.into_data().convert::<f32>().iter::<f32>().collect() };
            let rgb = values(out.rgb).into_iter().map(|x| x.clamp(0.0, 1.0)).collect();
            let (depth, opacity) = (values(out.depth.unsqueeze_dim::<2>(1)), values(out.opacity.unsqueeze_dim::<2>(1)));
            let render = FrameRender {
                rgb: ImageData::new(frame.image.width, frame.image.height, rgb),
                depth,
                opacity,
                layers: None,
            };
            let (psnr, ssim) = frame_quality(&render, v, f);
            let n = frame.image.len();
            let copy = FrameRender {
                rgb: train.frames[reference].image.composite(v.background),
                depth: vec![0.0; n],
                opacity: vec![1.0; n],
                layers: None,
            };
            let copy_psnr = frame_quality(&copy, v, f).0;
            views.push(StereoView { name: frame.name.clone(), render, psnr, ssim, reference, source, copy_psnr });
        }
    }
    Ok(StereoFit { net, config: net_config, steps, train_seconds: seconds, params, views })
}

/// Stereo Magnification's training as a [`TrainTask`]: a triplet, its MPI, the MSE on the
/// target's pixels, Adam. It does not validate in the loop (the held-out views are scored
/// after it) and keeps no checkpoints on disk: its good state is the loop's copy.
struct StereoTask<'a> {
    config: &'a RunConfig,
    train: &'a SceneSplit,
    depths: &'a [f32],
    neighbours: usize,
    train_device: Device,
    observer: &'a mut dyn FnMut(StepReport),
}

impl TrainTask for StereoTask<'_> {
    type State = StepState<MpiNet, ModuleOptimizer>;

    fn step(&mut self, mut s: Self::State) -> Result<(Self::State, StepOutcome), FitError> {
        let (frames, t) = (&self.train.frames, &self.config.train);
        let i = s.rng.below(frames.len());
        let near = nearest_frames(frames, frames[i].camera.centre(), Some(i));
        let j = near[s.rng.below(self.neighbours)];
        let k = loop {
            let k = near[s.rng.below(self.neighbours)];
            if k != j {
                break k;
            }
        };
        let target = &frames[k];
        let background = self.train.background;
        let pixels: Vec<usize> = (0..t.batch_size.max(1)).map(|_| s.rng.below(target.image.len())).collect();
        let device = &self.train_device;
        let rgb =
            render_view(&s.model, &frames[i], &frames[j], target, Some(&pixels), self.depths, background, device).rgb;
        let colors: Vec<f32> = pixels.iter().flat_map(|&p| target.image.rgb(p, background)).collect();
        let goal = Tensor::<2>::from_data(TensorData::new(colors, [pixels.len(), 3]), device);
        let loss = (rgb - goal).powf_scalar(2.0).mean();
        let raw_grads = loss.backward();
        let loss_value = f64::from(loss.into_scalar::<f32>());
        let lr = t.learning_rate(s.step) * s.lr_scale;
        if let Some(reason) = divergence(loss_value, &s.model, Some(&raw_grads)) {
            return Ok((s, StepOutcome::Diverged { reason, lr }));
        }
        let grads = GradientsParams::from_grads(raw_grads, &s.model);
        s.model = s.optim.step(lr, s.model, grads);
        s.step += 1;
        let outcome = StepOutcome::Done { loss: loss_value, psnr: psnr_from_mse(loss_value), lr, work: pixels.len() };
        Ok((s, outcome))
    }

    fn validates(&self) -> bool {
        false
    }

    fn validate(&mut self, _: &Self::State) -> (f64, Option<f64>) {
        (f64::NAN, None)
    }

    fn report(&mut self, report: StepReport) -> ControlFlow<()> {
        (self.observer)(report);
        ControlFlow::Continue(())
    }
}
