//! Compositing the planes an MPI ray crosses, in two equivalent ways.
//!
//! - [`over_composite`]: Porter–Duff "over", back to front, as Stereo Magnification writes it:
//!   start from the background and, for `k = D−1 … 0`, `out = c_k·α_k + out·(1 − α_k)`. Depth
//!   and opacity go through the same operator (starting from 0), and the weights are
//!   `w_k = α_k·Π_{j<k}(1 − α_j)`, so the result has the volume renderer's shape.
//! - [`volume_composite`]: the MPI as ray sampling — samples at the plane hits `t_k`, each
//!   holding the density that makes its interval `δ_k` (to the next plane; the last one to
//!   "infinity") exactly as opaque as the plane, `σ_k = −ln(1 − α_k)/δ_k`, rendered by the
//!   NeRF volume renderer (`render_rays`). `1 − α` is clamped at `MIN_TRANSMITTANCE` (an opaque
//!   plane gets optical depth `−ln 1e-30 ≈ 69`, fully opaque in f32).
//!
//! Both give `rgb = Σ w_k c_k + (1 − Σ w_k)·background`; `tests/tests/mpi.rs` checks that they
//! agree, values and gradients, and that they match a closed form.

use burn::prelude::*;

use crate::render::volume::{RenderOutput, deltas, render_rays};

/// Smallest `1 − α` the volume formulation takes a logarithm of.
pub const MIN_TRANSMITTANCE: f32 = 1e-30;

/// How an MPI's planes are composited (`model.mpi.compositing`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Compositing {
    /// Back-to-front over operator (the paper's).
    #[default]
    Over,
    /// Densities at the plane hits through the volume renderer.
    Volume,
}

/// Back-to-front over compositing.
///
/// # Shapes
/// - `rgb`: `[rays, planes, 3]`, `alpha`, `t`: `[rays, planes]`, `background`: `[rays, 3]`
pub fn over_composite(rgb: Tensor<3>, alpha: Tensor<2>, t: Tensor<2>, background: Tensor<2>) -> RenderOutput {
    let [rays, planes] = alpha.dims();
    let device = alpha.device();
    let a = |k: usize| alpha.clone().narrow(1, k, 1); // [rays, 1]
    let mut color = background; // [rays, 3]
    let mut depth = Tensor::<2>::zeros([rays, 1], &device);
    let mut opacity = Tensor::<2>::zeros([rays, 1], &device);
    for k in (0..planes).rev() {
        let (ak, keep) = (a(k), -a(k) + 1.0);
        let ck = rgb.clone().narrow(1, k, 1).reshape([rays, 3]);
        color = ck * ak.clone() + color * keep.clone();
        depth = t.clone().narrow(1, k, 1) * ak.clone() + depth * keep.clone();
        opacity = ak + opacity * keep;
    }
    let mut through = Tensor::<2>::ones([rays, 1], &device); // Π_{j<k}(1 − α_j)
    let mut weights = Vec::with_capacity(planes);
    for k in 0..planes {
        weights.push(through.clone() * a(k));
        through = through * (-a(k) + 1.0);
    }
    let weights = if planes == 0 { Tensor::zeros([rays, 0], &device) } else { Tensor::cat(weights, 1) };
    RenderOutput { rgb: color, depth: depth.reshape([rays]), opacity: opacity.reshape([rays]), weights: Some(weights) }
}

/// The same planes as samples of a density field through [`render_rays`].
///
/// # Shapes
/// - `rgb`: `[rays, planes, 3]`, `alpha`, `t`: `[rays, planes]`, `ray_norm`: `[rays, 1]`,
///   `background`: `[rays, 3]`
pub fn volume_composite(
    rgb: Tensor<3>,
    alpha: Tensor<2>,
    t: Tensor<2>,
    ray_norm: Tensor<2>,
    background: Tensor<2>,
) -> RenderOutput {
    let delta = (deltas(t.clone()) * ray_norm.clone()).clamp_min(1e-12); // [rays, planes], world units
    let optical_depth = -((-alpha + 1.0).clamp_min(MIN_TRANSMITTANCE).log()); // −ln(1 − α)
    let sigma = optical_depth / delta;
    render_rays(sigma, rgb, t, ray_norm, background)
}
