//! NeRF's positional encoding (`kernels/frequency_encode.rs`) as CubeCL kernels: a unit per
//! output value forwards, a unit per input value backwards. GPUs have fast `f32` `sin` and
//! `cos` (and often no `f64`), so each value is computed directly at its frequency, as the
//! tensor path does, rather than by the CPU's `f64` double-angle recurrence.

use burn::tensor::{DType, Shape};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::empty_device_dtype;
use burn_cubecl::tensor::CubeTensor;
use cubecl::prelude::*;

use super::{buffer, launch_dims, upload};
use crate::kernels::frequency_encode::FrequencyLayout;

#[cube(launch)]
fn forward_kernel(
    x: &[f32],
    freqs: &[f32],
    output: &mut [f32],
    #[comptime] d: usize,
    #[comptime] octaves: usize,
    #[comptime] raw: usize,
) {
    if ABSOLUTE_POS >= output.len() {
        terminate!();
    }
    let width = raw + 2 * octaves * d;
    let point = ABSOLUTE_POS / width;
    let col = ABSOLUTE_POS % width;
    if col < raw {
        output[ABSOLUTE_POS] = x[point * d + col];
    } else {
        let e = col - raw;
        let r = e % (2 * d);
        let a = freqs[e / (2 * d)] * x[point * d + r % d];
        output[ABSOLUTE_POS] = select(r < d, f32::sin(a), f32::cos(a));
    }
}

#[cube(launch)]
fn backward_kernel(
    x: &[f32],
    freqs: &[f32],
    grad: &[f32],
    d_x: &mut [f32],
    #[comptime] d: usize,
    #[comptime] octaves: usize,
    #[comptime] raw: usize,
) {
    if ABSOLUTE_POS >= d_x.len() {
        terminate!();
    }
    let width = raw + 2 * octaves * d;
    let point = ABSOLUTE_POS / d;
    let j = ABSOLUTE_POS % d;
    let v = x[ABSOLUTE_POS];
    let g = point * width;
    let mut acc = 0.0f32;
    if j < raw {
        acc = grad[g + j];
    }
    for k in 0..octaves {
        let f = freqs[k];
        let at = g + raw + k * 2 * d + j;
        acc += f * (grad[at] * f32::cos(f * v) - grad[at + d] * f32::sin(f * v));
    }
    d_x[ABSOLUTE_POS] = acc;
}

/// The frequencies `2ᵏπ` as the tensor path computes them.
fn frequencies(like: &CubeTensor, octaves: usize) -> CubeTensor {
    let f: Vec<f32> = (0..octaves.max(1)).map(|k| std::f32::consts::PI * 2f32.powi(k as i32)).collect();
    upload(like, &f, DType::F32)
}

/// `x` `[N, d]` (`f32`) → `[N, layout.width(d)]`.
pub fn forward(x: CubeTensor, layout: FrequencyLayout) -> CubeTensor {
    let x = into_contiguous(x);
    let (n, d) = (x.meta.shape()[0], x.meta.shape()[1]);
    let width = layout.width(d);
    let output = empty_device_dtype(x.client.clone(), x.device.clone(), Shape::new([n, width]), DType::F32);
    let units = n * width;
    if units == 0 {
        return output;
    }
    let freqs = frequencies(&x, layout.octaves);
    let (cube_count, cube_dim) = launch_dims(&x.client, units);
    forward_kernel::launch(
        &x.client,
        cube_count,
        cube_dim,
        buffer(&x),
        buffer(&freqs),
        buffer(&output),
        d,
        layout.octaves,
        if layout.include_input { d } else { 0 },
    );
    output
}

/// `∂L/∂x` `[N, d]` from the output's gradient `grad` `[N, layout.width(d)]` (`f32`).
pub fn backward(x: CubeTensor, grad: CubeTensor, layout: FrequencyLayout) -> CubeTensor {
    let (x, grad) = (into_contiguous(x), into_contiguous(grad));
    let (n, d) = (x.meta.shape()[0], x.meta.shape()[1]);
    let d_x = empty_device_dtype(x.client.clone(), x.device.clone(), Shape::new([n, d]), DType::F32);
    let units = n * d;
    if units == 0 {
        return d_x;
    }
    let freqs = frequencies(&x, layout.octaves);
    let (cube_count, cube_dim) = launch_dims(&x.client, units);
    backward_kernel::launch(
        &x.client,
        cube_count,
        cube_dim,
        buffer(&x),
        buffer(&freqs),
        buffer(&grad),
        buffer(&d_x),
        d,
        layout.octaves,
        if layout.include_input { d } else { 0 },
    );
    d_x
}
