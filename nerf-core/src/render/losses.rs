//! Photometric losses of the scene models.

use burn::prelude::*;

/// `mean((rendered − target)²)` over every ray and channel.
///
/// # Shapes
/// - `rendered`, `target`: `[rays, 3]` → `[1]`
pub fn mse(rendered: Tensor<2>, target: Tensor<2>) -> Tensor<1> {
    (rendered - target).powf_scalar(2.0).mean()
}

/// NeRF-W's loss (Martin-Brualla et al. 2021, eq. 13):
/// `mean_r(‖C − Ĉ‖² / 2β̂² + ln β̂) + λ_u · mean(σ_τ)` (`ln β̂ = ½ ln β̂²`).
///
/// # Shapes
/// - `rendered`, `target`: `[rays, 3]`; `beta`: `[rays]` (β_min included); `transient_sigma`:
///   `[samples]` → `[1]`
pub fn nerfw_loss(
    rendered: Tensor<2>,
    target: Tensor<2>,
    beta: Tensor<1>,
    transient_sigma: Tensor<1>,
    density_weight: f32,
) -> Tensor<1> {
    let rays = beta.dims()[0];
    let squared = (rendered - target).powf_scalar(2.0).sum_dim(1).reshape([rays]); // [rays]
    let data = (squared / (beta.clone().powf_scalar(2.0) * 2.0)).mean() + beta.log().mean();
    data + transient_sigma.mean() * density_weight
}
