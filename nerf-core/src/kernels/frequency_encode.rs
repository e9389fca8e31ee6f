//! NeRF's positional encoding (`encoding/frequency_encoding.rs`, Mildenhall et al. 2020, eq. 4)
//! fused into one pass: `x` `[N, d]` → `[N, d·raw + 2·L·d]` with the layout documented there
//! (`[x, sin(2⁰πx), cos(2⁰πx), …, sin(2^{L−1}πx), cos(2^{L−1}πx)]`, each block over all `d`
//! inputs). The tensor path (a broadcast product, `sin`, `cos`, a `stack`, a `reshape` and a
//! `cat`, each a pass over the output) is its oracle.
//!
//! On the CPU the octaves come from one `sin_cos` per input, in `f64`, and the double-angle
//! recurrence `sin 2θ = 2 sin θ cos θ`, `cos 2θ = cos²θ − sin²θ` (also in `f64`: its error stays
//! near 1e-14 over the octaves used here): one transcendental call per input instead of `2L`.
//! The values are those of the tensor path's `f32` arguments `aₖ = fl(fl(2ᵏπ)·x)`, not of the
//! exact angles `θₖ = 2ᵏπx`: `aₖ` differs from `θₖ` by the argument's rounding `eₖ` (up to 3e-5
//! at `2⁷π·x ≈ 600`), and `sin aₖ = sin θₖ cos eₖ + cos θₖ sin eₖ` with `sin eₖ`, `cos eₖ` from
//! their Taylor series (to `e⁵`, exact `sin_cos` past `|e| = 0.01`). So the fused op equals the
//! tensor path, and the GPU kernel (which evaluates `sin aₖ` directly), to `f32` rounding, and
//! backends stay as close as they were.
//!
//! Backward: `∂L/∂x = g_raw + Σₖ 2ᵏπ (g_sin,k · cos(2ᵏπx) − g_cos,k · sin(2ᵏπx))`, the same
//! recurrence recomputed. NeRF's inputs (sample points, view directions) carry no gradient,
//! so training never runs it; it is there so that an encoding of a trained input is right.
//!
//! | backend | implementation |
//! |---|---|
//! | `Flex` | plain Rust on the input in place, points split across threads |
//! | `NdArray` | the same, on a copy of the data |
//! | `Cube` (wgpu, CUDA) | a CubeCL kernel, a unit per output value ([`cube::frequency_encode`]) |
//! | `Autodiff` | the backward above, through the inner backend's `frequency_encode_backward` |
//!
//! [`cube::frequency_encode`]: crate::kernels::cube::frequency_encode

// `NdArray` is deprecated upstream but still one of the project's backends; the macro's
// generated dispatch names it outside any item an attribute could cover.
#![allow(deprecated)]

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind, unary};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, TensorMetadata, backend_extension};
use burn::prelude::*;
use rayon::prelude::*;

use crate::kernels::cube::{self, all_f32};
use crate::kernels::host::{dims2, flex_f32, par_zeros, read_f32, write_f32};

/// Points per task.
const POINTS_PER_TASK: usize = 2048;

/// The encoding's shape: `octaves` (`L`) and whether the raw input comes first.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrequencyLayout {
    pub octaves: usize,
    pub include_input: bool,
}

impl FrequencyLayout {
    /// Output columns for `d` inputs.
    pub fn width(&self, d: usize) -> usize {
        d * usize::from(self.include_input) + 2 * self.octaves * d
    }
}

/// The fused positional encoding as a backend extension.
#[backend_extension(Flex, NdArray, Cube, Autodiff, Fusion: cfg(feature = "fusion"))]
pub trait FrequencyEncodeOps: Backend {
    /// `x` `[N, d]` → `[N, layout.width(d)]`.
    #[fusion(dtype = x, shape = Shape::new([x[0], layout.width(x[1])]))]
    fn frequency_encode(x: FloatTensor<Self>, layout: FrequencyLayout) -> FloatTensor<Self>;

    /// `∂L/∂x` `[N, d]` from the output's gradient `grad` `[N, layout.width(d)]`.
    #[fusion(dtype = x, shape = x)]
    fn frequency_encode_backward(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        layout: FrequencyLayout,
    ) -> FloatTensor<Self>;
}

/// Encodes `x` `[N, d]` (see the module doc); differentiable in `x` on an autodiff device.
///
/// # Shapes
/// - returns `[N, layout.width(d)]`
pub fn frequency_encode(x: Tensor<2>, layout: FrequencyLayout) -> Tensor<2> {
    Tensor::from_dispatch(Dispatch::frequency_encode(x.into_dispatch(), layout))
}

/// `Fₖ = fl(2ᵏπ)`, the tensor path's `f32` frequency of octave `k`.
#[inline]
fn frequency(k: usize) -> f32 {
    // A power of two scales exactly: the same value as `π · 2f32.powi(k)`.
    std::f32::consts::PI * (1u64 << k) as f32
}

/// `sin` and `cos` of `fl(Fₖ·x)` octave after octave (see the module doc).
struct Octaves {
    x: f32,
    /// `θₖ = 2ᵏπx` in `f64` and its `sin`, `cos` (from the recurrence).
    theta: f64,
    s: f64,
    c: f64,
}

impl Octaves {
    fn new(x: f32) -> Self {
        let theta = std::f64::consts::PI * f64::from(x);
        let (s, c) = theta.sin_cos();
        Self { x, theta, s, c }
    }

    /// `(sin aₖ, cos aₖ)` for octave `k` (called with `k = 0, 1, …` in order).
    #[inline]
    fn next(&mut self, k: usize) -> (f64, f64) {
        let e = f64::from(frequency(k) * self.x) - self.theta;
        let (se, ce) = if e.abs() < 0.01 {
            let e2 = e * e;
            (e * (1.0 - e2 / 6.0 * (1.0 - e2 / 20.0)), 1.0 - e2 / 2.0 * (1.0 - e2 / 12.0))
        } else {
            e.sin_cos()
        };
        let out = (self.s * ce + self.c * se, self.c * ce - self.s * se);
        (self.s, self.c, self.theta) = (2.0 * self.s * self.c, (self.c - self.s) * (self.c + self.s), 2.0 * self.theta);
        out
    }
}

/// Forward on the host: `x` `[N · d]` → `[N · width]`.
pub fn encode_host(x: &[f32], d: usize, layout: FrequencyLayout) -> Vec<f32> {
    let width = layout.width(d);
    let raw = if layout.include_input { d } else { 0 };
    let n = x.len().checked_div(d).unwrap_or(0);
    let mut out = par_zeros(n * width);
    if width == 0 {
        return out;
    }
    out.par_chunks_mut(POINTS_PER_TASK * width).zip(x.par_chunks(POINTS_PER_TASK * d)).for_each(|(out, x)| {
        for (o, p) in out.chunks_exact_mut(width).zip(x.chunks_exact(d)) {
            o[..raw].copy_from_slice(&p[..raw]);
            for (j, &v) in p.iter().enumerate() {
                let mut octave = Octaves::new(v);
                for k in 0..layout.octaves {
                    let (s, c) = octave.next(k);
                    let at = raw + k * 2 * d + j;
                    o[at] = s as f32;
                    o[at + d] = c as f32;
                }
            }
        }
    });
    out
}

/// Backward on the host: `grad` `[N · width]` → `∂L/∂x` `[N · d]`.
pub fn encode_backward_host(x: &[f32], grad: &[f32], d: usize, layout: FrequencyLayout) -> Vec<f32> {
    let width = layout.width(d);
    let raw = if layout.include_input { d } else { 0 };
    let mut out = par_zeros(x.len());
    if d == 0 || width == 0 {
        return out;
    }
    out.par_chunks_mut(POINTS_PER_TASK * d)
        .zip(x.par_chunks(POINTS_PER_TASK * d))
        .zip(grad.par_chunks(POINTS_PER_TASK * width))
        .for_each(|((out, x), grad)| {
            for ((o, p), g) in out.chunks_exact_mut(d).zip(x.chunks_exact(d)).zip(grad.chunks_exact(width)) {
                for (j, &v) in p.iter().enumerate() {
                    let mut acc = if j < raw { f64::from(g[j]) } else { 0.0 };
                    let mut octave = Octaves::new(v);
                    for k in 0..layout.octaves {
                        let (s, c) = octave.next(k);
                        let at = raw + k * 2 * d + j;
                        // d/dx sin(Fₖx) = Fₖ cos(Fₖx), with Fₖ the tensor path's f32 frequency.
                        acc += f64::from(frequency(k)) * (f64::from(g[at]) * c - f64::from(g[at + d]) * s);
                    }
                    o[j] = acc as f32;
                }
            }
        });
    out
}

fn encode_on<B: Backend>(x: FloatTensor<B>, layout: FrequencyLayout) -> FloatTensor<B> {
    let device = x.device();
    let [n, d] = dims2::<B>(&x);
    write_f32::<B>(encode_host(&read_f32::<B>(x), d, layout), [n, layout.width(d)], &device)
}

fn encode_backward_on<B: Backend>(x: FloatTensor<B>, grad: FloatTensor<B>, layout: FrequencyLayout) -> FloatTensor<B> {
    let device = x.device();
    let [n, d] = dims2::<B>(&x);
    write_f32::<B>(encode_backward_host(&read_f32::<B>(x), &read_f32::<B>(grad), d, layout), [n, d], &device)
}

impl FrequencyEncodeOps for burn::backend::Flex {
    fn frequency_encode(x: FloatTensor<Self>, layout: FrequencyLayout) -> FloatTensor<Self> {
        let [n, d] = dims2::<Self>(&x);
        match flex_f32(&x) {
            Some(v) => FlexTensor::from_data(TensorData::new(encode_host(v, d, layout), [n, layout.width(d)])),
            None => encode_on::<Self>(x, layout),
        }
    }

    fn frequency_encode_backward(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        layout: FrequencyLayout,
    ) -> FloatTensor<Self> {
        let [n, d] = dims2::<Self>(&x);
        match (flex_f32(&x), flex_f32(&grad)) {
            (Some(v), Some(g)) => FlexTensor::from_data(TensorData::new(encode_backward_host(v, g, d, layout), [n, d])),
            _ => encode_backward_on::<Self>(x, grad, layout),
        }
    }
}

/// `NdArray`: the host code on a copy of the data.
impl FrequencyEncodeOps for burn::backend::NdArray {
    fn frequency_encode(x: FloatTensor<Self>, layout: FrequencyLayout) -> FloatTensor<Self> {
        encode_on::<Self>(x, layout)
    }

    fn frequency_encode_backward(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        layout: FrequencyLayout,
    ) -> FloatTensor<Self> {
        encode_backward_on::<Self>(x, grad, layout)
    }
}

/// `Cube`: the CubeCL kernels (the host code for a dtype other than `f32`).
impl FrequencyEncodeOps for burn_cubecl::CubeBackend {
    fn frequency_encode(x: FloatTensor<Self>, layout: FrequencyLayout) -> FloatTensor<Self> {
        if all_f32(&[&x]) { cube::frequency_encode::forward(x, layout) } else { encode_on::<Self>(x, layout) }
    }

    fn frequency_encode_backward(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        layout: FrequencyLayout,
    ) -> FloatTensor<Self> {
        if all_f32(&[&x, &grad]) {
            cube::frequency_encode::backward(x, grad, layout)
        } else {
            encode_backward_on::<Self>(x, grad, layout)
        }
    }
}

/// The backward step: `∂L/∂x` from the output's gradient.
#[derive(Debug)]
struct FrequencyEncodeBackward;

impl<B: FrequencyEncodeOps> Backward<B, 1> for FrequencyEncodeBackward {
    /// The input and the layout.
    type State = (FloatTensor<B>, FrequencyLayout);

    fn backward(self, ops: Ops<Self::State, 1>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let (x, layout) = ops.state;
        unary::<B, _>(ops.parents, ops.node, grads, |grad| B::frequency_encode_backward(x, grad, layout));
    }
}

impl<B: FrequencyEncodeOps, C: CheckpointStrategy> FrequencyEncodeOps for Autodiff<B, C> {
    fn frequency_encode(x: FloatTensor<Self>, layout: FrequencyLayout) -> FloatTensor<Self> {
        match FrequencyEncodeBackward.prepare::<C>([x.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let x = x.into_primitive();
                let out = B::frequency_encode(x.clone(), layout);
                prep.finish((x, layout), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::frequency_encode(x.into_primitive(), layout)),
        }
    }

    fn frequency_encode_backward(
        x: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        layout: FrequencyLayout,
    ) -> FloatTensor<Self> {
        let (x, grad) = (<Self as AutodiffBackend>::inner(x), <Self as AutodiffBackend>::inner(grad));
        <Self as AutodiffBackend>::from_inner(B::frequency_encode_backward(x, grad, layout))
    }
}
