//! NeRF in the Wild's composite of a static and a transient field at the same packed samples.

use burn::prelude::*;

use crate::render::packed::PaddedLayout;
use crate::render::volume::{MAX_OPTICAL_DEPTH, RenderOutput, composite, compositing_weights};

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

/// Typed output of [`render_packed_nerfw`].
#[derive(Debug, Clone)]
pub struct NerfwRender {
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
/// - `Tᵢ = exp(−Σ_{j<i} (σ_s,ⱼ + σ_τ,ⱼ)δⱼ)`, `w_s,ᵢ = Tᵢ(1 − e^{−σ_s,ᵢδᵢ})`,
///   `w_τ,ᵢ = Tᵢ(1 − e^{−σ_τ,ᵢδᵢ})`;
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
// The packed layout's three slices and the two fields' tensors, as `render_packed` takes them.
#[allow(clippy::too_many_arguments)]
pub fn render_packed_nerfw(
    sigma: Tensor<1>,
    rgb: Tensor<2>,
    transient: &TransientSamples,
    beta_min: f32,
    layers: bool,
    ray_start: &[usize],
    t: &[f32],
    delta: &[f32],
    background: Tensor<2>,
) -> NerfwRender {
    let layout = PaddedLayout::new(ray_start, t, delta, &background.device());
    let (rays, width) = (layout.rays, layout.width);
    let sigma_s = layout.scalar(sigma);
    let sigma_t = layout.scalar(transient.sigma.clone());
    let rgb_s = layout.color(rgb);
    let rgb_t = layout.color(transient.rgb.clone());
    let beta = layout.scalar(transient.beta.clone());
    let alone = |sigma: &Tensor<2>, rgb: &Tensor<3>| {
        layers.then(|| {
            composite(
                compositing_weights(sigma.clone(), layout.delta.clone()),
                rgb.clone(),
                layout.t.clone(),
                background.clone(),
            )
        })
    };
    let (static_only, transient_only) = (alone(&sigma_s, &rgb_s), alone(&sigma_t, &rgb_t));
    let tau_s = (sigma_s.clamp_min(0.0) * layout.delta.clone()).clamp_max(MAX_OPTICAL_DEPTH); // [rays, width]
    let tau_t = (sigma_t.clamp_min(0.0) * layout.delta.clone()).clamp_max(MAX_OPTICAL_DEPTH);
    let inclusive = (tau_s.clone() + tau_t.clone()).cumsum(1);
    let zeros = Tensor::<2>::zeros([rays, 1], &background.device());
    let exclusive =
        if width == 1 { zeros } else { Tensor::cat(vec![zeros, inclusive.clone().narrow(1, 0, width - 1)], 1) };
    let transmittance = (-exclusive).exp();
    let w_s = transmittance.clone() * (-((-tau_s).exp()) + 1.0);
    let w_t = transmittance * (-((-tau_t).exp()) + 1.0);
    let through = (-inclusive.narrow(1, width - 1, 1)).exp(); // [rays, 1]
    let color = (w_s.clone().reshape([rays, width, 1]) * rgb_s).sum_dim(1).reshape([rays, 3])
        + (w_t.clone().reshape([rays, width, 1]) * rgb_t).sum_dim(1).reshape([rays, 3]);
    let rgb = color + through.clone() * background;
    let weights = w_s + w_t.clone();
    let depth = (weights.clone() * layout.t).sum_dim(1).reshape([rays]);
    let opacity = (-through + 1.0).reshape([rays]);
    let beta = (w_t * beta).sum_dim(1).reshape([rays]) + beta_min;
    NerfwRender {
        full: RenderOutput { rgb, depth, opacity, weights: Some(weights) },
        beta,
        static_only,
        transient_only,
    }
}
