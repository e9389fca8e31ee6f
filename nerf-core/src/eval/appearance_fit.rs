//! Test-time appearance (NeRF-W §5): a held-out photo has no latent of its own, so one is
//! fitted to part of it with the model frozen. NeRF-W's protocol fits the left half of each
//! test image and scores the right half, so the fit never sees the pixels it is scored on.
//!
//! The latent starts at the mean of the training latents and takes `steps` Adam steps
//! (β = 0.9, 0.999, ε = 1e-8) on the MSE of `rays` random rays of the given pixel columns per
//! step. Rays are drawn from `Rng::new(frame, LATENT_FIT_STREAM)`: a frame's fit is
//! reproducible and independent of the run's seed.

use std::ops::Range;

use burn::prelude::*;
use nerf_data::SceneSplit;

use crate::models::forward_options::ForwardOptions;
use crate::models::nerfw::appearance::Appearance;
use crate::models::scene_model::SceneModel;
use nerf_data::Rng;

/// Stream of the ray draws ("latf").
pub const LATENT_FIT_STREAM: u64 = 0x6c61_7466;

/// How a held-out latent is fitted.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LatentFit {
    pub steps: usize,
    pub lr: f64,
    /// Rays per step.
    pub rays: usize,
}

/// Fits an appearance latent to the pixels of frame `frame` of `split` in `columns`, the model
/// frozen. `None` when the model has no appearance latents. `model` must live on an autodiff
/// device (the trainer's model, or one loaded on `device.autodiff()`).
pub fn fit_appearance(
    model: &SceneModel,
    split: &SceneSplit,
    frame: usize,
    columns: Range<usize>,
    options: &LatentFit,
) -> Option<Vec<f32>> {
    let table = model.appearance()?;
    let device = table.latents.val().device();
    let dim = table.dim();
    let mut z: Vec<f32> = table.mean().into_data().convert::<f32>().iter::<f32>().collect();
    let frozen = model.clone().no_grad();
    let (mut m, mut v) = (vec![0f64; dim], vec![0f64; dim]);
    let (b1, b2, eps) = (0.9f64, 0.999f64, 1e-8f64);
    let mut rng = Rng::new(frame as u64, LATENT_FIT_STREAM);
    for step in 1..=options.steps {
        let rays = split.sample_frame_rays(&mut rng, frame, options.rays.max(1), columns.clone());
        if rays.is_empty() {
            break;
        }
        let latent = Tensor::<1>::from_data(TensorData::new(z.clone(), [dim]), &device).require_grad();
        let forward = ForwardOptions::render(Appearance::Latent(latent.clone()));
        let out = frozen.forward(&rays, &device, &forward, None);
        let target =
            Tensor::<2>::from_data(TensorData::new(rays.colors[..out.rays * 3].to_vec(), [out.rays, 3]), &device);
        let loss = (out.render.rgb - target).powf_scalar(2.0).mean();
        let grads = loss.backward();
        let Some(g) = latent.grad(&grads) else { break };
        let g: Vec<f32> = g.into_data().convert::<f32>().iter::<f32>().collect();
        for k in 0..dim {
            let gk = f64::from(g[k]);
            m[k] = b1 * m[k] + (1.0 - b1) * gk;
            v[k] = b2 * v[k] + (1.0 - b2) * gk * gk;
            let (mh, vh) = (m[k] / (1.0 - b1.powi(step as i32)), v[k] / (1.0 - b2.powi(step as i32)));
            z[k] -= (options.lr * mh / (vh.sqrt() + eps)) as f32;
        }
    }
    Some(z)
}
