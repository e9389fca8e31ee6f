//! Volume rendering of **packed** samples (`render/packed.rs`) fused into one pass per ray:
//! `τᵢ = min(max(σᵢ, 0)·δᵢ, MAX_OPTICAL_DEPTH)`, `Tᵢ = exp(−Σ_{j<i} τⱼ)`, `wᵢ = Tᵢ(1 − e^{−τᵢ})`
//! (Max 1995; NeRF eq. 3), and per ray `rgb = Σ wᵢcᵢ + (1 − Σ wᵢ)·background`,
//! `depth = Σ wᵢtᵢ`, `opacity = Σ wᵢ`. No padded layout: each ray reads its own
//! `ray_start[r]..ray_start[r+1]`, empty rays included.
//!
//! Backward, as a reverse scan over each ray (as instant-ngp and nerfacc do). With the
//! output gradients `g_c` (colour), `g_d` (depth) and `g_a` (opacity), every weight enters
//! the loss through `sᵢ = g_c·(cᵢ − background) + g_d·tᵢ + g_a`, and
//! `∂L/∂τᵢ = T_{i+1}·sᵢ − Σ_{k>i} wₖsₖ` (raising `τᵢ` adds to `wᵢ` what it takes from every
//! later weight), so `∂L/∂σᵢ = δᵢ·∂L/∂τᵢ` where neither clamp is active, and
//! `∂L/∂cᵢ = wᵢ·g_c`. The background gets no gradient (it is data: white, or a random colour
//! per ray).
//!
//! | backend | implementation |
//! |---|---|
//! | `Flex` | plain Rust on the tensors' memory in place, rays split across threads |
//! | `NdArray` | the same host code, on a copy of the data |
//! | `Cube` (wgpu, CUDA) | CubeCL kernels, a unit per ray ([`cube::packed_composite`]) |
//! | `Autodiff` | the reverse scan above, through the inner backend's `packed_composite_backward` |
//!
//! [`cube::packed_composite`]: crate::kernels::cube::packed_composite

// `NdArray` is deprecated upstream but still one of the project's backends; the macro's
// generated dispatch names it outside any item an attribute could cover.
#![allow(deprecated)]

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, TensorMetadata, backend_extension};
use burn::prelude::*;
use rayon::prelude::*;

use crate::kernels::cube::{self, all_f32};
use crate::kernels::host::{flex_f32, read_f32, write_f32};
use crate::render::MAX_OPTICAL_DEPTH;

/// Rays per task.
const RAYS_PER_TASK: usize = 256;

/// The packed layout on the host: ray `r`'s samples are `ray_start[r]..ray_start[r+1]`, at ray
/// parameters `t` with interval lengths `delta` (world units). The op reads `t` and `δ` as a
/// tensor `[S, 2]` ([`PackedLayout::t_delta`]), so that samples marched on the device
/// (`kernels/ray_march.rs`) composite without coming back.
#[derive(Debug, Clone, PartialEq)]
pub struct PackedLayout {
    pub ray_start: Vec<usize>,
    pub t: Vec<f32>,
    pub delta: Vec<f32>,
}

impl PackedLayout {
    pub fn rays(&self) -> usize {
        self.ray_start.len().saturating_sub(1)
    }

    pub fn samples(&self) -> usize {
        self.t.len()
    }

    /// `t` and `δ` side by side, `[S · 2]`.
    pub fn t_delta(&self) -> Vec<f32> {
        self.t.iter().zip(&self.delta).flat_map(|(t, d)| [*t, *d]).collect()
    }
}

/// The fused packed composite as a backend extension.
#[backend_extension(Flex, NdArray, Cube, Autodiff, Fusion: cfg(feature = "fusion"))]
pub trait PackedCompositeOps: Backend {
    /// `sigma` `[S]`, `rgb` `[S, 3]`, `background` `[R, 3]`, `t_delta` `[S, 2]` and the rays'
    /// `R + 1` starts → `[R, 5]`: colour, depth, opacity.
    #[fusion(dtype = sigma, shape = Shape::new([ray_start.len().saturating_sub(1), 5]))]
    fn packed_composite(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> FloatTensor<Self>;

    /// The gradients of `sigma` `[S]` and `rgb` `[S, 3]` from the output's, `grad` `[R, 5]`.
    #[fusion(meta = |sigma, rgb, _background, _t_delta, _grad, _ray_start| (sigma.clone(), rgb.clone()))]
    fn packed_composite_backward(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>);
}

/// What [`packed_composite`] returns.
#[derive(Debug, Clone)]
pub struct PackedRender {
    /// `[rays, 3]`
    pub rgb: Tensor<2>,
    /// `[rays]` `Σ wᵢtᵢ`
    pub depth: Tensor<1>,
    /// `[rays]` `Σ wᵢ`
    pub opacity: Tensor<1>,
}

/// Composites packed samples (see the module doc); differentiable in `sigma` and `rgb` on an
/// autodiff device.
///
/// # Shapes
/// - `sigma`: `[S]`, `rgb`: `[S, 3]`, `background`: `[R, 3]`, `layout`: `R + 1` starts, `S` samples
pub fn packed_composite(
    sigma: Tensor<1>,
    rgb: Tensor<2>,
    background: Tensor<2>,
    layout: &PackedLayout,
) -> PackedRender {
    let device = background.device().inner();
    let t_delta = Tensor::from_data(TensorData::new(layout.t_delta(), [layout.samples(), 2]), &device);
    packed_composite_on(sigma, rgb, background, t_delta, &layout.ray_start)
}

/// [`packed_composite`] with `t` and `δ` already a tensor `[S, 2]` (samples marched on the
/// device) and the rays' starts `ray_start` `[R + 1]`.
pub fn packed_composite_on(
    sigma: Tensor<1>,
    rgb: Tensor<2>,
    background: Tensor<2>,
    t_delta: Tensor<2>,
    ray_start: &[usize],
) -> PackedRender {
    let rays = ray_start.len().saturating_sub(1);
    let out: Tensor<2> = Tensor::from_dispatch(Dispatch::packed_composite(
        sigma.into_dispatch(),
        rgb.into_dispatch(),
        background.into_dispatch(),
        t_delta.inner().into_dispatch(),
        ray_start.to_vec(),
    ));
    PackedRender {
        rgb: out.clone().narrow(1, 0, 3),
        depth: out.clone().narrow(1, 3, 1).reshape([rays]),
        opacity: out.narrow(1, 4, 1).reshape([rays]),
    }
}

/// `τ = min(max(σ, 0)·δ, MAX_OPTICAL_DEPTH)`, and whether `σ` passes its gradient through.
#[inline]
fn optical_depth(sigma: f32, delta: f32) -> (f32, bool) {
    let tau = sigma.max(0.0) * delta;
    if tau > MAX_OPTICAL_DEPTH { (MAX_OPTICAL_DEPTH, false) } else { (tau, sigma > 0.0) }
}

/// Forward on the host: `[R · 5]`.
pub fn composite_host(
    sigma: &[f32],
    rgb: &[f32],
    background: &[f32],
    t_delta: &[f32],
    ray_start: &[usize],
) -> Vec<f32> {
    let rays = ray_start.len().saturating_sub(1);
    let mut out = vec![0f32; rays * 5];
    out.par_chunks_mut(RAYS_PER_TASK * 5).enumerate().for_each(|(task, out)| {
        for (j, o) in out.chunks_exact_mut(5).enumerate() {
            let r = task * RAYS_PER_TASK + j;
            let (mut optical, mut c, mut depth, mut opacity) = (0f32, [0f32; 3], 0f32, 0f32);
            for i in ray_start[r]..ray_start[r + 1] {
                let (tau, _) = optical_depth(sigma[i], t_delta[i * 2 + 1]);
                let w = (-optical).exp() * (1.0 - (-tau).exp());
                optical += tau;
                for k in 0..3 {
                    c[k] += w * rgb[i * 3 + k];
                }
                depth += w * t_delta[i * 2];
                opacity += w;
            }
            for k in 0..3 {
                o[k] = c[k] + (1.0 - opacity) * background[r * 3 + k];
            }
            o[3] = depth;
            o[4] = opacity;
        }
    });
    out
}

/// Backward on the host: `(dσ [S], drgb [S · 3])` from `grad` `[R · 5]`.
pub fn composite_backward_host(
    sigma: &[f32],
    rgb: &[f32],
    background: &[f32],
    t_delta: &[f32],
    grad: &[f32],
    ray_start: &[usize],
) -> (Vec<f32>, Vec<f32>) {
    let rays = ray_start.len().saturating_sub(1);
    let samples = t_delta.len() / 2;
    let (mut d_sigma, mut d_rgb) = (vec![0f32; samples], vec![0f32; samples * 3]);
    // Split the packed outputs at the tasks' ray boundaries, so each task owns its samples.
    let mut tasks = Vec::new();
    let (mut ds_rest, mut dc_rest) = (d_sigma.as_mut_slice(), d_rgb.as_mut_slice());
    for first in (0..rays).step_by(RAYS_PER_TASK) {
        let last = (first + RAYS_PER_TASK).min(rays);
        let n = ray_start[last] - ray_start[first];
        let (ds, rest) = ds_rest.split_at_mut(n);
        ds_rest = rest;
        let (dc, rest) = dc_rest.split_at_mut(n * 3);
        dc_rest = rest;
        tasks.push((first..last, ds, dc));
    }
    tasks.into_par_iter().for_each(|(range, ds, dc)| {
        let base = ray_start[range.start];
        let mut w = Vec::new();
        let mut kept = Vec::new();
        for r in range {
            let g = &grad[r * 5..r * 5 + 5];
            let bg = &background[r * 3..r * 3 + 3];
            let (start, end) = (ray_start[r], ray_start[r + 1]);
            // Forward again: the weights and each sample's transmittance after it.
            w.clear();
            kept.clear();
            let mut optical = 0f32;
            for i in start..end {
                let (tau, passes) = optical_depth(sigma[i], t_delta[i * 2 + 1]);
                w.push((-optical).exp() * (1.0 - (-tau).exp()));
                optical += tau;
                kept.push(((-optical).exp(), passes));
            }
            // Reverse scan: `after` = Σ_{k>i} wₖsₖ.
            let mut after = 0f32;
            for (j, i) in (start..end).enumerate().rev() {
                let c = &rgb[i * 3..i * 3 + 3];
                let s = (0..3).map(|k| g[k] * (c[k] - bg[k])).sum::<f32>() + g[3] * t_delta[i * 2] + g[4];
                let (t_next, passes) = kept[j];
                if passes {
                    ds[i - base] = t_delta[i * 2 + 1] * (t_next * s - after);
                }
                for k in 0..3 {
                    dc[(i - base) * 3 + k] = w[j] * g[k];
                }
                after += w[j] * s;
            }
        }
    });
    (d_sigma, d_rgb)
}

fn composite_on<B: Backend>(
    sigma: FloatTensor<B>,
    rgb: FloatTensor<B>,
    background: FloatTensor<B>,
    t_delta: FloatTensor<B>,
    ray_start: &[usize],
) -> FloatTensor<B> {
    let device = background.device();
    let (s, c, b, td) = (read_f32::<B>(sigma), read_f32::<B>(rgb), read_f32::<B>(background), read_f32::<B>(t_delta));
    let out = composite_host(&s, &c, &b, &td, ray_start);
    write_f32::<B>(out, [ray_start.len().saturating_sub(1), 5], &device)
}

fn composite_backward_on<B: Backend>(
    sigma: FloatTensor<B>,
    rgb: FloatTensor<B>,
    background: FloatTensor<B>,
    t_delta: FloatTensor<B>,
    grad: FloatTensor<B>,
    ray_start: &[usize],
) -> (FloatTensor<B>, FloatTensor<B>) {
    let device = grad.device();
    let td = read_f32::<B>(t_delta);
    let (ds, dc) = composite_backward_host(
        &read_f32::<B>(sigma),
        &read_f32::<B>(rgb),
        &read_f32::<B>(background),
        &td,
        &read_f32::<B>(grad),
        ray_start,
    );
    let s = td.len() / 2;
    (B::float_from_data(TensorData::new(ds, [s]), &device), B::float_from_data(TensorData::new(dc, [s, 3]), &device))
}

impl PackedCompositeOps for burn::backend::Flex {
    fn packed_composite(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> FloatTensor<Self> {
        match (flex_f32(&sigma), flex_f32(&rgb), flex_f32(&background), flex_f32(&t_delta)) {
            (Some(s), Some(c), Some(b), Some(td)) => {
                let rays = ray_start.len().saturating_sub(1);
                FlexTensor::from_data(TensorData::new(composite_host(s, c, b, td, &ray_start), [rays, 5]))
            }
            _ => composite_on::<Self>(sigma, rgb, background, t_delta, &ray_start),
        }
    }

    fn packed_composite_backward(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        match (flex_f32(&sigma), flex_f32(&rgb), flex_f32(&background), flex_f32(&t_delta), flex_f32(&grad)) {
            (Some(s), Some(c), Some(b), Some(td), Some(g)) => {
                let (ds, dc) = composite_backward_host(s, c, b, td, g, &ray_start);
                let n = td.len() / 2;
                (FlexTensor::from_data(TensorData::new(ds, [n])), FlexTensor::from_data(TensorData::new(dc, [n, 3])))
            }
            _ => composite_backward_on::<Self>(sigma, rgb, background, t_delta, grad, &ray_start),
        }
    }
}

/// `NdArray`: the host code on a copy of the data.
impl PackedCompositeOps for burn::backend::NdArray {
    fn packed_composite(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> FloatTensor<Self> {
        composite_on::<Self>(sigma, rgb, background, t_delta, &ray_start)
    }

    fn packed_composite_backward(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        composite_backward_on::<Self>(sigma, rgb, background, t_delta, grad, &ray_start)
    }
}

/// `Cube`: the CubeCL kernels (the host code for a dtype other than `f32`).
impl PackedCompositeOps for burn_cubecl::CubeBackend {
    fn packed_composite(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> FloatTensor<Self> {
        if all_f32(&[&sigma, &rgb, &background, &t_delta]) {
            cube::packed_composite::forward(sigma, rgb, background, t_delta, &ray_start)
        } else {
            composite_on::<Self>(sigma, rgb, background, t_delta, &ray_start)
        }
    }

    fn packed_composite_backward(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        if all_f32(&[&sigma, &rgb, &background, &t_delta, &grad]) {
            cube::packed_composite::backward(sigma, rgb, background, t_delta, grad, &ray_start)
        } else {
            composite_backward_on::<Self>(sigma, rgb, background, t_delta, grad, &ray_start)
        }
    }
}

/// The backward step: σ's and the colours' gradients from the output's.
#[derive(Debug)]
struct PackedCompositeBackward;

impl<B: PackedCompositeOps> Backward<B, 2> for PackedCompositeBackward {
    /// σ, the colours, the background, `t` and `δ`, and the rays' starts.
    type State = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, Vec<usize>);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let (sigma, rgb, background, t_delta, ray_start) = ops.state;
        let grad = grads.consume::<B>(&ops.node);
        let (d_sigma, d_rgb) = B::packed_composite_backward(sigma, rgb, background, t_delta, grad, ray_start);
        let [sigma_node, rgb_node] = ops.parents;
        if let Some(node) = sigma_node {
            grads.register::<B>(node.id, d_sigma);
        }
        if let Some(node) = rgb_node {
            grads.register::<B>(node.id, d_rgb);
        }
    }
}

impl<B: PackedCompositeOps, C: CheckpointStrategy> PackedCompositeOps for Autodiff<B, C> {
    fn packed_composite(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> FloatTensor<Self> {
        let background = <Self as AutodiffBackend>::inner(background);
        let t_delta = <Self as AutodiffBackend>::inner(t_delta);
        match PackedCompositeBackward.prepare::<C>([sigma.node(), rgb.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (s, c) = (sigma.into_primitive(), rgb.into_primitive());
                let out =
                    B::packed_composite(s.clone(), c.clone(), background.clone(), t_delta.clone(), ray_start.clone());
                prep.finish((s, c, background, t_delta, ray_start), out)
            }
            OpsKind::UnTracked(prep) => prep.finish(B::packed_composite(
                sigma.into_primitive(),
                rgb.into_primitive(),
                background,
                t_delta,
                ray_start,
            )),
        }
    }

    fn packed_composite_backward(
        sigma: FloatTensor<Self>,
        rgb: FloatTensor<Self>,
        background: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        ray_start: Vec<usize>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let inner = <Self as AutodiffBackend>::inner;
        let (ds, dc) = B::packed_composite_backward(
            inner(sigma),
            inner(rgb),
            inner(background),
            inner(t_delta),
            inner(grad),
            ray_start,
        );
        (<Self as AutodiffBackend>::from_inner(ds), <Self as AutodiffBackend>::from_inner(dc))
    }
}
