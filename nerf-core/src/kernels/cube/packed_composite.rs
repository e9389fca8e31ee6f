//! The packed volume composite (`kernels/packed_composite.rs`) as CubeCL kernels: one unit
//! per ray walks its own `ray_start[r]..ray_start[r+1]` samples, no padded layout.
//!
//! - forward: `τᵢ = min(max(σᵢ, 0)·δᵢ, MAX_OPTICAL_DEPTH)`, `wᵢ = e^{−Σ_{j<i}τⱼ}(1 − e^{−τᵢ})`,
//!   colour (over the ray's background), depth and opacity written as the ray's 5 outputs;
//! - backward: the module's `∂L/∂τᵢ = T_{i+1}·sᵢ − Σ_{k>i} wₖsₖ` without per-sample storage:
//!   a first pass sums `Σₖ wₖsₖ` over the ray, a second walks forward again and takes the
//!   suffix sum as that total minus the prefix so far (the host code keeps the ray's weights
//!   and scans backwards; the two agree to rounding). No atomics: each sample belongs to one
//!   ray, so each unit writes only its own samples' gradients.

use burn::tensor::{DType, Shape};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::{empty_device_dtype, zeros_client};
use burn_cubecl::tensor::CubeTensor;
use cubecl::prelude::*;

use super::{buffer, launch_dims, upload};
use crate::render::MAX_OPTICAL_DEPTH;

// The kernels write the clamp as the literal 100.0.
const _: () = assert!(MAX_OPTICAL_DEPTH == 100.0);

/// `τ` before the clamp (`max(σ, 0)·δ`).
#[cube]
fn raw_depth(sigma: f32, delta: f32) -> f32 {
    f32::max(sigma, 0.0) * delta
}

#[cube(launch)]
fn forward_kernel(
    sigma: &[f32],
    rgb: &[f32],
    background: &[f32],
    ray_start: &[u32],
    t_delta: &[f32],
    output: &mut [f32],
) {
    let rays = ray_start.len() - 1;
    if ABSOLUTE_POS >= rays {
        terminate!();
    }
    let r = ABSOLUTE_POS;
    let start = usize::cast_from(ray_start[r]);
    let end = usize::cast_from(ray_start[r + 1]);
    let mut optical = 0.0f32;
    let mut c0 = 0.0f32;
    let mut c1 = 0.0f32;
    let mut c2 = 0.0f32;
    let mut depth = 0.0f32;
    let mut opacity = 0.0f32;
    for i in start..end {
        let tau = f32::min(raw_depth(sigma[i], t_delta[i * 2 + 1]), 100.0);
        let w = f32::exp(0.0 - optical) * (1.0 - f32::exp(0.0 - tau));
        optical += tau;
        c0 += w * rgb[i * 3];
        c1 += w * rgb[i * 3 + 1];
        c2 += w * rgb[i * 3 + 2];
        depth += w * t_delta[i * 2];
        opacity += w;
    }
    let clear = 1.0 - opacity;
    output[r * 5] = c0 + clear * background[r * 3];
    output[r * 5 + 1] = c1 + clear * background[r * 3 + 1];
    output[r * 5 + 2] = c2 + clear * background[r * 3 + 2];
    output[r * 5 + 3] = depth;
    output[r * 5 + 4] = opacity;
}

#[cube(launch)]
#[allow(clippy::too_many_arguments)]
fn backward_kernel(
    sigma: &[f32],
    rgb: &[f32],
    background: &[f32],
    grad: &[f32],
    ray_start: &[u32],
    t_delta: &[f32],
    d_sigma: &mut [f32],
    d_rgb: &mut [f32],
) {
    let rays = ray_start.len() - 1;
    if ABSOLUTE_POS >= rays {
        terminate!();
    }
    let r = ABSOLUTE_POS;
    let start = usize::cast_from(ray_start[r]);
    let end = usize::cast_from(ray_start[r + 1]);
    let g0 = grad[r * 5];
    let g1 = grad[r * 5 + 1];
    let g2 = grad[r * 5 + 2];
    let g_depth = grad[r * 5 + 3];
    let g_opacity = grad[r * 5 + 4];
    let b0 = background[r * 3];
    let b1 = background[r * 3 + 1];
    let b2 = background[r * 3 + 2];
    // First pass: Σ wₖsₖ over the ray.
    let mut optical = 0.0f32;
    let mut total = 0.0f32;
    for i in start..end {
        let tau = f32::min(raw_depth(sigma[i], t_delta[i * 2 + 1]), 100.0);
        let w = f32::exp(0.0 - optical) * (1.0 - f32::exp(0.0 - tau));
        optical += tau;
        let s = g0 * (rgb[i * 3] - b0)
            + g1 * (rgb[i * 3 + 1] - b1)
            + g2 * (rgb[i * 3 + 2] - b2)
            + g_depth * t_delta[i * 2]
            + g_opacity;
        total += w * s;
    }
    // Second pass: each sample's gradients, with Σ_{k>i} wₖsₖ = total − Σ_{k≤i} wₖsₖ.
    optical = 0.0;
    let mut done = 0.0f32;
    for i in start..end {
        let raw = raw_depth(sigma[i], t_delta[i * 2 + 1]);
        let tau = f32::min(raw, 100.0);
        let w = f32::exp(0.0 - optical) * (1.0 - f32::exp(0.0 - tau));
        optical += tau;
        let s = g0 * (rgb[i * 3] - b0)
            + g1 * (rgb[i * 3 + 1] - b1)
            + g2 * (rgb[i * 3 + 2] - b2)
            + g_depth * t_delta[i * 2]
            + g_opacity;
        done += w * s;
        let mut ds = 0.0f32;
        // σ passes its gradient where neither clamp is active (as `optical_depth` on the host).
        if raw <= 100.0 && sigma[i] > 0.0 {
            ds = t_delta[i * 2 + 1] * (f32::exp(0.0 - optical) * s - (total - done));
        }
        d_sigma[i] = ds;
        d_rgb[i * 3] = w * g0;
        d_rgb[i * 3 + 1] = w * g1;
        d_rgb[i * 3 + 2] = w * g2;
    }
}

/// The rays' starts as the kernels read them (`u32`).
fn starts(like: &CubeTensor, ray_start: &[usize]) -> CubeTensor {
    let starts: Vec<u32> = ray_start.iter().map(|&s| s as u32).collect();
    upload(like, &starts, DType::U32)
}

/// `[R, 5]` (colour, depth, opacity) of `f32` `sigma` `[S]`, `rgb` `[S, 3]`, `background` `[R, 3]`
/// with `t_delta` `[S, 2]`.
pub fn forward(
    sigma: CubeTensor,
    rgb: CubeTensor,
    background: CubeTensor,
    t_delta: CubeTensor,
    ray_start: &[usize],
) -> CubeTensor {
    let (sigma, rgb, background) = (into_contiguous(sigma), into_contiguous(rgb), into_contiguous(background));
    let t_delta = into_contiguous(t_delta);
    let client = background.client.clone();
    let rays = ray_start.len().saturating_sub(1);
    let output = empty_device_dtype(client.clone(), background.device.clone(), Shape::new([rays, 5]), DType::F32);
    if rays == 0 {
        return output;
    }
    let ray_start = starts(&background, ray_start);
    let (cube_count, cube_dim) = launch_dims(&client, rays);
    forward_kernel::launch(
        &client,
        cube_count,
        cube_dim,
        buffer(&sigma),
        buffer(&rgb),
        buffer(&background),
        buffer(&ray_start),
        buffer(&t_delta),
        buffer(&output),
    );
    output
}

/// The gradients of `sigma` `[S]` and `rgb` `[S, 3]` from the output's `grad` `[R, 5]`.
pub fn backward(
    sigma: CubeTensor,
    rgb: CubeTensor,
    background: CubeTensor,
    t_delta: CubeTensor,
    grad: CubeTensor,
    ray_start: &[usize],
) -> (CubeTensor, CubeTensor) {
    let (sigma, rgb) = (into_contiguous(sigma), into_contiguous(rgb));
    let (background, grad, t_delta) = (into_contiguous(background), into_contiguous(grad), into_contiguous(t_delta));
    let client = grad.client.clone();
    let rays = ray_start.len().saturating_sub(1);
    let samples = ray_start.last().copied().unwrap_or(0);
    let device = grad.device.clone();
    let d_sigma = zeros_client(client.clone(), device.clone(), Shape::new([samples]), DType::F32);
    let d_rgb = zeros_client(client.clone(), device, Shape::new([samples, 3]), DType::F32);
    if rays == 0 || samples == 0 {
        return (d_sigma, d_rgb);
    }
    let ray_start = starts(&grad, ray_start);
    let (cube_count, cube_dim) = launch_dims(&client, rays);
    backward_kernel::launch(
        &client,
        cube_count,
        cube_dim,
        buffer(&sigma),
        buffer(&rgb),
        buffer(&background),
        buffer(&grad),
        buffer(&ray_start),
        buffer(&t_delta),
        buffer(&d_sigma),
        buffer(&d_rgb),
    );
    (d_sigma, d_rgb)
}
