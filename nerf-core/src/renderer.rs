//! Differentiable volume rendering (Max 1995; NeRF eq. 3), a parameter-free module.
//!
//! For samples `t₁ < … < t_S` along a ray with densities `σᵢ` and colours `cᵢ`:
//! - `δᵢ = (tᵢ₊₁ − tᵢ)·|d|` (the world-space length of the interval; `d` is the unnormalised
//!   ray direction), and the last interval `δ_S = LAST_DELTA·|d|` stands for "to infinity";
//! - `αᵢ = 1 − exp(−σᵢδᵢ)`, `Tᵢ = exp(−Σ_{j<i} σⱼδⱼ)` (an **exclusive cumulative sum** in log
//!   space, never a long product of `(1 − α)`), `wᵢ = Tᵢαᵢ`;
//! - `rgb = Σ wᵢcᵢ + (1 − Σ wᵢ)·background`, `depth = Σ wᵢtᵢ` (expected depth, in the ray
//!   parameter: along the optical axis for camera rays), `opacity = Σ wᵢ = 1 − exp(−Σ σᵢδᵢ)`.
//!
//! Stability: the exclusive sum is built by shifting the inclusive one (never `cumsum − σδ`,
//! which gives `∞ − ∞ = NaN` for huge densities); densities are clamped at 0 from below and
//! `σδ` at `MAX_OPTICAL_DEPTH` from above, past which `exp(−σδ)` is 0 in f32 anyway.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use crate::chunked_select::select_rows;

/// Length standing for the last interval (the NeRF paper's 1e10).
pub const LAST_DELTA: f32 = 1e10;
/// Largest optical depth `σδ` of one interval; `exp(−100)` is below f32's smallest normal.
pub const MAX_OPTICAL_DEPTH: f32 = 100.0;

/// What shows where a ray's opacity is below one.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Background {
    /// `(1, 1, 1)`: the NeRF-synthetic benchmark's convention.
    White,
    Black,
    /// A fixed colour in `[0, 1]³`.
    Color([f32; 3]),
    /// Uniform random colour per ray in training (forces the field to model opacity);
    /// white at evaluation.
    Random,
}

/// Per-ray outputs of [`render_rays`].
#[derive(Debug, Clone)]
pub struct RenderOutput {
    /// `[rays, 3]`
    pub rgb: Tensor<2>,
    /// `[rays]` expected ray parameter `Σ wᵢtᵢ`.
    pub depth: Tensor<1>,
    /// `[rays]` accumulated opacity `Σ wᵢ`.
    pub opacity: Tensor<1>,
    /// `[rays, samples]`
    pub weights: Tensor<2>,
}

/// Interval lengths along the ray parameter: `[rays, samples]`, the last one `LAST_DELTA`.
pub fn deltas(t: Tensor<2>) -> Tensor<2> {
    let [rays, samples] = t.dims();
    let last = Tensor::<2>::full([rays, 1], LAST_DELTA, &t.device());
    if samples == 1 {
        return last;
    }
    let diff = t.clone().narrow(1, 1, samples - 1) - t.narrow(1, 0, samples - 1);
    Tensor::cat(vec![diff.clamp_min(0.0), last], 1)
}

/// Compositing weights `wᵢ = Tᵢαᵢ` from densities and interval lengths (world units).
///
/// # Shapes
/// - `sigma`, `delta`: `[rays, samples]` → `[rays, samples]`
pub fn compositing_weights(sigma: Tensor<2>, delta: Tensor<2>) -> Tensor<2> {
    let [rays, samples] = sigma.dims();
    let tau = (sigma.clamp_min(0.0) * delta).clamp_max(MAX_OPTICAL_DEPTH); // σδ, [rays, samples]
    let inclusive = tau.clone().cumsum(1);
    let zeros = Tensor::<2>::zeros([rays, 1], &tau.device());
    let exclusive = if samples == 1 {
        zeros
    } else {
        Tensor::cat(vec![zeros, inclusive.narrow(1, 0, samples - 1)], 1)
    };
    let transmittance = (-exclusive).exp(); // Tᵢ
    let alpha = -((-tau).exp()) + 1.0; // αᵢ
    transmittance * alpha
}

/// Renders rays from per-sample densities and colours.
///
/// # Shapes
/// - `sigma`: `[rays, samples]` (≥ 0 after the field's activation)
/// - `rgb`: `[rays, samples, 3]`
/// - `t`: `[rays, samples]` sample positions along the ray parameter, ascending
/// - `ray_norm`: `[rays, 1]` `|d|` of each ray's direction
/// - `background`: `[rays, 3]`
pub fn render_rays(
    sigma: Tensor<2>,
    rgb: Tensor<3>,
    t: Tensor<2>,
    ray_norm: Tensor<2>,
    background: Tensor<2>,
) -> RenderOutput {
    let delta = deltas(t.clone()) * ray_norm; // [rays, samples]
    let weights = compositing_weights(sigma, delta); // [rays, samples]
    composite(weights, rgb, t, background)
}

/// `rgb = Σ wᵢcᵢ + (1 − Σ wᵢ)·background`, `depth = Σ wᵢtᵢ`, `opacity = Σ wᵢ`.
fn composite(weights: Tensor<2>, rgb: Tensor<3>, t: Tensor<2>, background: Tensor<2>) -> RenderOutput {
    let [rays, samples] = weights.dims();
    let w3 = weights.clone().reshape([rays, samples, 1]);
    let colour = (w3 * rgb).sum_dim(1).reshape([rays, 3]); // [rays, 3]
    let opacity = weights.clone().sum_dim(1); // [rays, 1]
    let rgb = colour + (-opacity.clone() + 1.0) * background;
    let depth = (weights.clone() * t).sum_dim(1).reshape([rays]);
    RenderOutput { rgb, depth, opacity: opacity.reshape([rays]), weights }
}

/// Packed samples scattered into a padded `[rays, width]` layout: `map[r·width + j]` is the
/// packed index of ray `r`'s `j`-th sample, or `samples` (a zero row appended to the values)
/// for padding, whose `t` and `δ` are 0.
struct PaddedLayout {
    rays: usize,
    width: usize,
    map: Vec<i32>,
    t: Tensor<2>,
    delta: Tensor<2>,
}

impl PaddedLayout {
    fn new(ray_start: &[usize], t: &[f32], delta: &[f32], device: &Device) -> Self {
        let rays = ray_start.len().saturating_sub(1);
        let m = t.len();
        let width = ray_start.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0).max(1);
        let mut map = vec![m as i32; rays * width];
        let (mut t_pad, mut d_pad) = (vec![0f32; rays * width], vec![0f32; rays * width]);
        for r in 0..rays {
            for (j, i) in (ray_start[r]..ray_start[r + 1]).enumerate() {
                map[r * width + j] = i as i32;
                t_pad[r * width + j] = t[i];
                d_pad[r * width + j] = delta[i];
            }
        }
        let t = Tensor::<2>::from_data(TensorData::new(t_pad, [rays, width]), device);
        let delta = Tensor::<2>::from_data(TensorData::new(d_pad, [rays, width]), device);
        Self { rays, width, map, t, delta }
    }

    /// `[samples]` → `[rays, width]` (padding 0).
    fn scalar(&self, v: Tensor<1>) -> Tensor<2> {
        let ext = Tensor::cat(vec![v.clone(), Tensor::zeros([1], &v.device())], 0);
        select_rows(ext, &self.map).reshape([self.rays, self.width])
    }

    /// `[samples, 3]` → `[rays, width, 3]` (padding 0).
    fn colour(&self, v: Tensor<2>) -> Tensor<3> {
        let ext = Tensor::cat(vec![v.clone(), Tensor::zeros([1, 3], &v.device())], 0);
        select_rows(ext, &self.map).reshape([self.rays, self.width, 3])
    }
}

/// Renders **packed** samples (a ray's samples one after another, `ray_start[r]..ray_start[r+1]`,
/// any number per ray, zero included), as the ray marcher produces them.
///
/// The packed values are scattered into a padded `[rays, max_per_ray]` layout by one `select`
/// from the values with a zero row appended: padding slots point at that row and get
/// `σ = 0, δ = 0`, so they have `α = 0` and change neither transmittance nor colour. Gradients
/// flow back through the `select` (a scatter-add, chunked: see `chunked_select`) to the packed
/// values.
///
/// # Shapes
/// - `sigma`: `[samples]`, `rgb`: `[samples, 3]`
/// - `ray_start`: `rays + 1` offsets; `t`, `delta`: `[samples]` (δ in world units)
/// - `background`: `[rays, 3]`
pub fn render_packed(sigma: Tensor<1>, rgb: Tensor<2>, ray_start: &[usize], t: &[f32], delta: &[f32], background: Tensor<2>) -> RenderOutput {
    let layout = PaddedLayout::new(ray_start, t, delta, &background.device());
    let weights = compositing_weights(layout.scalar(sigma), layout.delta.clone());
    composite(weights, layout.colour(rgb), layout.t, background)
}

/// Per-sample outputs of a transient field (NeRF-W), packed like the static ones.
#[derive(Debug, Clone)]
pub struct TransientSamples {
    /// `[samples]` transient density σ_τ ≥ 0
    pub sigma: Tensor<1>,
    /// `[samples, 3]`
    pub rgb: Tensor<2>,
    /// `[samples]` uncertainty β > 0
    pub beta: Tensor<1>,
}

/// Typed output of [`render_packed_wild`].
#[derive(Debug, Clone)]
pub struct WildRender {
    /// The static + transient composite (what training compares with the photo).
    pub full: RenderOutput,
    /// `[rays]` the rendered uncertainty `β̂ = Σ Tᵢ α(σ_τ,ᵢδᵢ) βᵢ + β_min`.
    pub beta: Tensor<1>,
    /// The static field alone (what novel views show), when `layers` was asked for.
    pub static_only: Option<RenderOutput>,
    /// The transient field alone, on the background, when `layers` was asked for.
    pub transient_only: Option<RenderOutput>,
}

/// NeRF-W's composite (Martin-Brualla et al. 2021, eqs. 8 and 10) of a static and a transient
/// field at the same packed samples:
/// - `Tᵢ = exp(−Σ_{j<i} (σ_s,ⱼ + σ_τ,ⱼ)δⱼ)`, `w_s,ᵢ = Tᵢ(1 − e^{−σ_s,ᵢδᵢ})`, `w_τ,ᵢ = Tᵢ(1 − e^{−σ_τ,ᵢδᵢ})`;
/// - `rgb = Σ w_s c_s + Σ w_τ c_τ + e^{−Σ (σ_s + σ_τ)δ}·background` (the background sees
///   what both fields let through);
/// - `depth = Σ (w_s + w_τ) t`, `opacity = 1 − e^{−Σ (σ_s + σ_τ)δ}`, `weights = w_s + w_τ`;
/// - `β̂ = Σ w_τ β + β_min`.
///
/// With `σ_τ = 0` everything but β̂ is [`render_packed`] of the static field. Optical depths
/// are clamped as in [`compositing_weights`]. `layers` also composites each field alone
/// (for renders; training does not need them).
///
/// # Shapes
/// - `sigma`: `[samples]`, `rgb`: `[samples, 3]`; `transient` the same
/// - `ray_start`: `rays + 1` offsets; `t`, `delta`: `[samples]`; `background`: `[rays, 3]`
pub fn render_packed_wild(
    sigma: Tensor<1>,
    rgb: Tensor<2>,
    transient: &TransientSamples,
    beta_min: f32,
    layers: bool,
    ray_start: &[usize],
    t: &[f32],
    delta: &[f32],
    background: Tensor<2>,
) -> WildRender {
    let layout = PaddedLayout::new(ray_start, t, delta, &background.device());
    let (rays, width) = (layout.rays, layout.width);
    let sigma_s = layout.scalar(sigma);
    let sigma_t = layout.scalar(transient.sigma.clone());
    let rgb_s = layout.colour(rgb);
    let rgb_t = layout.colour(transient.rgb.clone());
    let beta = layout.scalar(transient.beta.clone());
    let alone = |sigma: &Tensor<2>, rgb: &Tensor<3>| {
        layers.then(|| composite(compositing_weights(sigma.clone(), layout.delta.clone()), rgb.clone(), layout.t.clone(), background.clone()))
    };
    let (static_only, transient_only) = (alone(&sigma_s, &rgb_s), alone(&sigma_t, &rgb_t));
    let tau_s = (sigma_s.clamp_min(0.0) * layout.delta.clone()).clamp_max(MAX_OPTICAL_DEPTH); // [rays, width]
    let tau_t = (sigma_t.clamp_min(0.0) * layout.delta.clone()).clamp_max(MAX_OPTICAL_DEPTH);
    let inclusive = (tau_s.clone() + tau_t.clone()).cumsum(1);
    let zeros = Tensor::<2>::zeros([rays, 1], &background.device());
    let exclusive = if width == 1 { zeros } else { Tensor::cat(vec![zeros, inclusive.clone().narrow(1, 0, width - 1)], 1) };
    let transmittance = (-exclusive).exp();
    let w_s = transmittance.clone() * (-((-tau_s).exp()) + 1.0);
    let w_t = transmittance * (-((-tau_t).exp()) + 1.0);
    let through = (-inclusive.narrow(1, width - 1, 1)).exp(); // [rays, 1]
    let colour = (w_s.clone().reshape([rays, width, 1]) * rgb_s).sum_dim(1).reshape([rays, 3])
        + (w_t.clone().reshape([rays, width, 1]) * rgb_t).sum_dim(1).reshape([rays, 3]);
    let rgb = colour + through.clone() * background;
    let weights = w_s + w_t.clone();
    let depth = (weights.clone() * layout.t).sum_dim(1).reshape([rays]);
    let opacity = (-through + 1.0).reshape([rays]);
    let beta = (w_t * beta).sum_dim(1).reshape([rays]) + beta_min;
    WildRender { full: RenderOutput { rgb, depth, opacity, weights }, beta, static_only, transient_only }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev() -> Device {
        Device::flex()
    }

    fn t2(v: Vec<f32>, shape: [usize; 2]) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v, shape), &dev())
    }

    fn vals<const D: usize>(t: Tensor<D>) -> Vec<f32> {
        t.into_data().convert::<f32>().iter::<f32>().collect()
    }

    #[test]
    fn homogeneous_slab_matches_beer_lambert() {
        // σ = 0.7 on [2, 6] sampled at 64 points, nothing after the slab.
        let (sigma, near, far, s) = (0.7f32, 2.0f32, 6.0f32, 65usize);
        let t: Vec<f32> = (0..s).map(|i| near + (far - near) * i as f32 / (s - 1) as f32).collect();
        let mut sig = vec![sigma; s];
        sig[s - 1] = 0.0; // the interval after `far` is empty
        let rgb = Tensor::<3>::ones([1, s, 3], &dev()) * 0.25;
        let out = render_rays(t2(sig, [1, s]), rgb, t2(t.clone(), [1, s]), t2(vec![1.0], [1, 1]), t2(vec![1.0; 3], [1, 3]));
        let opacity = vals(out.opacity)[0];
        let want = 1.0 - (-sigma * (far - near)).exp();
        assert!((opacity - want).abs() < 1e-5, "{opacity} vs {want}");
        // Transmittance at each sample is exp(−σ(t − near)).
        let w = vals(out.weights);
        let dt = (far - near) / (s - 1) as f32;
        let alpha = 1.0 - (-sigma * dt).exp();
        for i in 0..s - 1 {
            let transmittance = (-sigma * (t[i] - near)).exp();
            assert!((w[i] - transmittance * alpha).abs() < 1e-5, "sample {i}");
        }
        // Colour: 0.25 where absorbed, white background elsewhere.
        let rgb = vals(out.rgb);
        assert!((rgb[0] - (0.25 * want + (1.0 - want))).abs() < 1e-5);
    }

    #[test]
    fn one_opaque_sample_returns_its_colour_and_depth() {
        let t = t2(vec![1.0, 2.0, 3.0], [1, 3]);
        let sigma = t2(vec![0.0, 1e6, 0.0], [1, 3]);
        let mut c = vec![0.0f32; 9];
        c[3..6].copy_from_slice(&[0.2, 0.4, 0.6]);
        let rgb = Tensor::<3>::from_data(TensorData::new(c, [1, 3, 3]), &dev());
        let out = render_rays(sigma, rgb, t, t2(vec![1.0], [1, 1]), t2(vec![1.0; 3], [1, 3]));
        let got = vals(out.rgb);
        for (g, w) in got.iter().zip([0.2, 0.4, 0.6]) {
            assert!((g - w).abs() < 1e-6, "{got:?}");
        }
        assert!((vals(out.depth)[0] - 2.0).abs() < 1e-6);
        assert!((vals(out.opacity)[0] - 1.0).abs() < 1e-6);
    }

    #[test]
    fn weights_sum_to_opacity_at_most_one() {
        let mut rng = crate::Rng::new(1, 2);
        let (r, s) = (16, 32);
        let sigma: Vec<f32> = (0..r * s).map(|_| (rng.uniform() * 5.0) as f32).collect();
        let mut t = Vec::new();
        for _ in 0..r {
            let mut acc = 0.0f32;
            for _ in 0..s {
                acc += (rng.uniform() * 0.2) as f32;
                t.push(acc);
            }
        }
        let rgb = Tensor::<3>::zeros([r, s, 3], &dev());
        let out = render_rays(t2(sigma, [r, s]), rgb, t2(t, [r, s]), t2(vec![1.0; r], [r, 1]), Tensor::zeros([r, 3], &dev()));
        let w = vals(out.weights.sum_dim(1));
        let o = vals(out.opacity);
        for (a, b) in w.iter().zip(&o) {
            assert!((a - b).abs() < 1e-6 && *b <= 1.0 + 1e-6 && *b >= 0.0);
        }
    }
}
