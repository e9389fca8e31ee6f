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

/// Length standing for the last interval (the NeRF paper's 1e10).
pub const LAST_DELTA: f32 = 1e10;
/// Largest optical depth `σδ` of one interval; `exp(−100)` is below f32's smallest normal.
pub const MAX_OPTICAL_DEPTH: f32 = 100.0;

/// Per-ray outputs of [`render_rays`].
#[derive(Debug, Clone)]
pub struct RenderOutput {
    /// `[rays, 3]`
    pub rgb: Tensor<2>,
    /// `[rays]` expected ray parameter `Σ wᵢtᵢ`.
    pub depth: Tensor<1>,
    /// `[rays]` accumulated opacity `Σ wᵢ`.
    pub opacity: Tensor<1>,
    /// `[rays, samples]` the compositing weights `wᵢ` in the renderer's padded layout; `None`
    /// from the fused packed composite (`kernels::packed_composite`), which never lays them out.
    pub weights: Option<Tensor<2>>,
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
    let exclusive = if samples == 1 { zeros } else { Tensor::cat(vec![zeros, inclusive.narrow(1, 0, samples - 1)], 1) };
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
pub(crate) fn composite(weights: Tensor<2>, rgb: Tensor<3>, t: Tensor<2>, background: Tensor<2>) -> RenderOutput {
    let [rays, samples] = weights.dims();
    let w3 = weights.clone().reshape([rays, samples, 1]);
    let color = (w3 * rgb).sum_dim(1).reshape([rays, 3]); // [rays, 3]
    let opacity = weights.clone().sum_dim(1); // [rays, 1]
    let rgb = color + (-opacity.clone() + 1.0) * background;
    let depth = (weights.clone() * t).sum_dim(1).reshape([rays]);
    RenderOutput { rgb, depth, opacity: opacity.reshape([rays]), weights: Some(weights) }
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
        let out =
            render_rays(t2(sig, [1, s]), rgb, t2(t.clone(), [1, s]), t2(vec![1.0], [1, 1]), t2(vec![1.0; 3], [1, 3]));
        let opacity = vals(out.opacity)[0];
        let want = 1.0 - (-sigma * (far - near)).exp();
        assert!((opacity - want).abs() < 1e-5, "{opacity} vs {want}");
        // Transmittance at each sample is exp(−σ(t − near)).
        let w = vals(out.weights.expect("padded weights"));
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
    fn one_opaque_sample_returns_its_color_and_depth() {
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
        let mut rng = nerf_data::Rng::new(1, 2);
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
        let out =
            render_rays(t2(sigma, [r, s]), rgb, t2(t, [r, s]), t2(vec![1.0; r], [r, 1]), Tensor::zeros([r, 3], &dev()));
        let w = vals(out.weights.expect("padded weights").sum_dim(1));
        let o = vals(out.opacity);
        for (a, b) in w.iter().zip(&o) {
            assert!((a - b).abs() < 1e-6 && *b <= 1.0 + 1e-6 && *b >= 0.0);
        }
    }
}
