//! The multiresolution hash encoding (Müller et al. 2022, eq. 1–3 of `encoding/hash_encoding.rs`)
//! fused into one pass: positions `[N, 3]` on the device and the table `[rows, F]` give the
//! features `[N, L·F]` directly, each the trilinear blend of its level's 8 corner rows. The
//! tensor path ([`HashEncoding::lookup`](crate::encoding::HashEncoding::lookup) on the host, an
//! upload of `N·L·8` rows and weights, a `select`, a product and a sum, and their autodiff) is
//! its oracle.
//!
//! Backward: the table's gradient
//! `∂L/∂table[r] = Σ_{points, corners with row r} w · ∂L/∂features`, a scatter-add. On the CPU
//! it runs level by level: the levels own disjoint row ranges of the table, so threads write
//! without atomics or private copies of the table, and each level's sum runs in point order, so
//! the result does not depend on the thread count. Positions have a gradient only when they
//! are tracked (pose refinement moves the sample points: `models/camera_opt`), `Jᵀ·∂L/∂features`
//! ([`encode_position_grad_host`]), on the host on every backend.
//!
//! | backend | implementation |
//! |---|---|
//! | `Flex` | plain Rust on the tensors' memory in place, multithreaded (points forward, levels backward) |
//! | `NdArray` | the same, on a copy of the tensors' data |
//! | `Cube` (wgpu, CUDA) | CubeCL kernels, a unit per point and level ([`cube::hash_encode`]) |
//! | `Autodiff` | the hand-written backward above, through the inner backend's `hash_encode_backward` |
//!
//! On `Cube` the backward adds with float atomics, or a compare-and-swap loop where the
//! adapter has none ([`AtomicAdd`]).
//!
//! [`cube::hash_encode`]: crate::kernels::cube::hash_encode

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

use crate::encoding::HashGeometry;
use crate::kernels::AtomicAdd;
use crate::kernels::cube::{self, all_f32};
use crate::kernels::host::{dims2, flex_f32, par_zeros, read_f32, write_f32};

/// Points per task of the forward pass.
const POINTS_PER_TASK: usize = 1024;

/// The fused hash encoding as a backend extension.
#[backend_extension(Flex, NdArray, Cube, Autodiff, Fusion: cfg(feature = "fusion"))]
pub trait HashEncodeOps: Backend {
    /// Features `[N, L·F]` of `positions` `[N, 3]` (world units, the geometry's box) from
    /// `table` `[rows, F]`.
    #[fusion(dtype = table, shape = Shape::new([positions[0], geometry.levels.len() * geometry.features]))]
    fn hash_encode(table: FloatTensor<Self>, positions: FloatTensor<Self>, geometry: HashGeometry)
    -> FloatTensor<Self>;

    /// The table's gradient `[rows, F]` from the features' gradient `grad` `[N, L·F]`; `mode`
    /// says how a GPU kernel adds (the CPU implementations need no atomics).
    #[fusion(dtype = grad, shape = Shape::new([geometry.table_rows(), geometry.features]))]
    fn hash_encode_backward(
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
        mode: AtomicAdd,
    ) -> FloatTensor<Self>;

    /// The positions' gradient `[N, 3]` from the features' gradient `grad` `[N, L·F]`
    /// (`Jᵀ·grad`, [`encode_position_grad_host`]): pose refinement's path to the cameras.
    #[fusion(dtype = grad, shape = Shape::new([positions[0], 3]))]
    fn hash_encode_position_backward(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self>;
}

/// Encodes `positions` `[N, 3]` with `table` `[rows, F]` (see the module doc); differentiable
/// in the table on an autodiff device.
///
/// # Shapes
/// - returns `[N, L·F]`
pub fn hash_encode(table: Tensor<2>, positions: Tensor<2>, geometry: &HashGeometry) -> Tensor<2> {
    Tensor::from_dispatch(Dispatch::hash_encode(table.into_dispatch(), positions.into_dispatch(), geometry.clone()))
}

/// The table's gradient `[rows, F]` from the features' gradient `grad` `[N, L·F]` at
/// `positions` `[N, 3]`, as the autodiff backward computes it, with the scatter-add `mode`
/// chosen (tests run both modes on the GPU backends).
pub fn hash_encode_table_grad(
    positions: Tensor<2>,
    grad: Tensor<2>,
    geometry: &HashGeometry,
    mode: AtomicAdd,
) -> Tensor<2> {
    Tensor::from_dispatch(Dispatch::hash_encode_backward(
        positions.into_dispatch(),
        grad.into_dispatch(),
        geometry.clone(),
        mode,
    ))
}

/// Forward on the host: `table` `[rows · F]`, `positions` `[N · 3]` → `[N · L·F]`.
pub fn encode_host(geometry: &HashGeometry, table: &[f32], positions: &[f32]) -> Vec<f32> {
    // The common feature counts get fixed-size inner loops (unrolled, no bounds checks).
    match geometry.features {
        1 => encode_fixed::<1>(geometry, table, positions),
        2 => encode_fixed::<2>(geometry, table, positions),
        4 => encode_fixed::<4>(geometry, table, positions),
        8 => encode_fixed::<8>(geometry, table, positions),
        _ => encode_any(geometry, table, positions),
    }
}

fn encode_fixed<const F: usize>(geometry: &HashGeometry, table: &[f32], positions: &[f32]) -> Vec<f32> {
    let levels = geometry.levels.len();
    let width = levels * F;
    let n = positions.len() / 3;
    let (rows, _) = table.as_chunks::<F>();
    let mut out = par_zeros(n * width);
    out.par_chunks_mut(POINTS_PER_TASK * width).zip(positions.par_chunks(POINTS_PER_TASK * 3)).for_each(
        |(out, positions)| {
            let units: Vec<[f32; 3]> =
                positions.chunks_exact(3).map(|p| geometry.normalise([p[0], p[1], p[2]])).collect();
            let mut corners = CornerBlock::new(units.len());
            // Level by level, and each level in two passes: the block's corner rows first, then
            // their reads, which no longer wait on the arithmetic (on the 2-core VM no faster than
            // point by point, within its noise; the backward's blocks were: kernels.md).
            for level in 0..levels {
                corners.fill(geometry, level, &units);
                for (dst, (r, w)) in out.chunks_exact_mut(width).zip(corners.rows.iter().zip(&corners.weights)) {
                    let mut acc = [0f32; F];
                    for (row, w) in r.iter().zip(w) {
                        let src = &rows[*row];
                        for k in 0..F {
                            acc[k] += w * src[k];
                        }
                    }
                    dst[level * F..(level + 1) * F].copy_from_slice(&acc);
                }
            }
        },
    );
    out
}

/// One level's corner rows and trilinear weights for a block of points.
struct CornerBlock {
    rows: Vec<[usize; 8]>,
    weights: Vec<[f32; 8]>,
}

impl CornerBlock {
    fn new(points: usize) -> Self {
        Self { rows: vec![[0; 8]; points], weights: vec![[0.0; 8]; points] }
    }

    /// The corners of `level` around each unit-cube point of `units` (as many as the block).
    fn fill(&mut self, geometry: &HashGeometry, level: usize, units: &[[f32; 3]]) {
        for ((r, w), u) in self.rows.iter_mut().zip(&mut self.weights).zip(units) {
            (*r, *w) = geometry.corners(level, *u);
        }
    }
}

fn encode_any(geometry: &HashGeometry, table: &[f32], positions: &[f32]) -> Vec<f32> {
    let (levels, f) = (geometry.levels.len(), geometry.features);
    let width = levels * f;
    let n = positions.len() / 3;
    let mut out = par_zeros(n * width);
    out.par_chunks_mut(POINTS_PER_TASK * width).zip(positions.par_chunks(POINTS_PER_TASK * 3)).for_each(
        |(out, positions)| {
            for (dst, p) in out.chunks_exact_mut(width).zip(positions.chunks_exact(3)) {
                let u = geometry.normalise([p[0], p[1], p[2]]);
                for level in 0..levels {
                    let (rows, weights) = geometry.corners(level, u);
                    let dst = &mut dst[level * f..(level + 1) * f];
                    for (row, w) in rows.iter().zip(weights) {
                        let src = &table[row * f..(row + 1) * f];
                        for k in 0..f {
                            dst[k] += w * src[k];
                        }
                    }
                }
            }
        },
    );
    out
}

/// Backward on the host: `grad` `[N · L·F]` → the table's gradient `[rows · F]`.
pub fn encode_backward_host(geometry: &HashGeometry, positions: &[f32], grad: &[f32]) -> Vec<f32> {
    match geometry.features {
        1 => encode_backward_fixed::<1>(geometry, positions, grad),
        2 => encode_backward_fixed::<2>(geometry, positions, grad),
        4 => encode_backward_fixed::<4>(geometry, positions, grad),
        8 => encode_backward_fixed::<8>(geometry, positions, grad),
        _ => encode_backward_any(geometry, positions, grad),
    }
}

/// The positions' gradient on the host: `grad` `[N · L·F]` → `Jᵀ·grad` `[N · 3]`, with `J`
/// the encoding's Jacobian `∂features/∂position` at `positions` `[N · 3]` (world units).
/// Within a cell the trilinear blend is linear in each axis:
/// `∂w_c/∂p_a = ±res/(max_a − min_a) · Π_{b≠a} w_{c,b}` (+ for the upper vertex), and 0 on an
/// axis where the point lies outside the box (the normalisation clamps it), so
/// `∂L/∂p_a = Σ_levels Σ_corners ∂w_c/∂p_a · (table[row_c] · grad_level)`: one pass over the
/// corners, as the forward pass makes them.
pub fn encode_position_grad_host(geometry: &HashGeometry, table: &[f32], positions: &[f32], grad: &[f32]) -> Vec<f32> {
    let (levels, f) = (geometry.levels.len(), geometry.features);
    let width = levels * f;
    let n = positions.len() / 3;
    // ∂u_a/∂p_a inside the box (the normalisation's slope), 0 where it clamps.
    let slope: [f32; 3] = std::array::from_fn(|a| 1.0 / (geometry.aabb_max[a] - geometry.aabb_min[a]));
    let mut out = par_zeros(n * 3);
    out.par_chunks_mut(POINTS_PER_TASK * 3)
        .zip(positions.par_chunks(POINTS_PER_TASK * 3))
        .zip(grad.par_chunks(POINTS_PER_TASK * width))
        .for_each(|((out, positions), grad)| {
            for ((dst, p), g) in out.chunks_exact_mut(3).zip(positions.chunks_exact(3)).zip(grad.chunks_exact(width)) {
                let u = geometry.normalise([p[0], p[1], p[2]]);
                let du: [f32; 3] = std::array::from_fn(|a| {
                    let inside = p[a] > geometry.aabb_min[a] && p[a] < geometry.aabb_max[a];
                    if inside { slope[a] } else { 0.0 }
                });
                let mut acc = [0f32; 3];
                for level in 0..levels {
                    let lv = &geometry.levels[level];
                    let res = lv.resolution as f32;
                    let (rows, _) = geometry.corners(level, u);
                    // The per-axis weights of the lower and upper vertex, as `corners` makes them.
                    let frac: [f32; 3] = std::array::from_fn(|a| {
                        let x = u[a] * res;
                        x - ((x as usize).min(lv.resolution - 1)) as f32
                    });
                    let w = |a: usize, bit: usize| if bit == 1 { frac[a] } else { 1.0 - frac[a] };
                    let g = &g[level * f..(level + 1) * f];
                    let mut level_acc = [0f32; 3];
                    for (corner, row) in rows.iter().enumerate() {
                        let (bx, by, bz) = (corner & 1, corner >> 1 & 1, corner >> 2 & 1);
                        let sign = |bit: usize| if bit == 1 { 1.0 } else { -1.0 };
                        let (wx, wy, wz) = (w(0, bx), w(1, by), w(2, bz));
                        let dot: f32 = table[row * f..(row + 1) * f].iter().zip(g).map(|(t, g)| t * g).sum();
                        level_acc[0] += sign(bx) * wy * wz * dot;
                        level_acc[1] += sign(by) * wx * wz * dot;
                        level_acc[2] += sign(bz) * wx * wy * dot;
                    }
                    for a in 0..3 {
                        acc[a] += res * du[a] * level_acc[a];
                    }
                }
                dst.copy_from_slice(&acc);
            }
        });
    out
}

fn position_backward_on<B: Backend>(
    table: FloatTensor<B>,
    positions: FloatTensor<B>,
    grad: FloatTensor<B>,
    geometry: &HashGeometry,
) -> FloatTensor<B> {
    let device = grad.device();
    let n = dims2::<B>(&positions)[0];
    let out =
        encode_position_grad_host(geometry, &read_f32::<B>(table), &read_f32::<B>(positions), &read_f32::<B>(grad));
    write_f32::<B>(out, [n, 3], &device)
}

/// One disjoint slice of the table per level.
fn level_slices<'a>(geometry: &HashGeometry, out: &'a mut [f32]) -> Vec<&'a mut [f32]> {
    let mut slices = Vec::with_capacity(geometry.levels.len());
    let mut rest = out;
    for lv in &geometry.levels {
        let (head, tail) = rest.split_at_mut(lv.rows * geometry.features);
        slices.push(head);
        rest = tail;
    }
    slices
}

fn encode_backward_fixed<const F: usize>(geometry: &HashGeometry, positions: &[f32], grad: &[f32]) -> Vec<f32> {
    let width = geometry.levels.len() * F;
    let mut out = par_zeros(geometry.table_rows() * F);
    level_slices(geometry, &mut out).into_par_iter().enumerate().for_each(|(level, dst)| {
        let offset = geometry.levels[level].offset;
        let (dst, _) = dst.as_chunks_mut::<F>();
        let mut corners = CornerBlock::new(POINTS_PER_TASK);
        let mut units = Vec::with_capacity(POINTS_PER_TASK);
        // Blocks of points in order, each in two passes as in the forward pass: the corners,
        // then the adds (in point order, so the sums do not depend on the blocking).
        for (positions, grad) in positions.chunks(POINTS_PER_TASK * 3).zip(grad.chunks(POINTS_PER_TASK * width)) {
            units.clear();
            units.extend(positions.chunks_exact(3).map(|p| geometry.normalise([p[0], p[1], p[2]])));
            corners.fill(geometry, level, &units);
            let blocks = corners.rows.iter().zip(&corners.weights);
            for (g, (r, w)) in grad.chunks_exact(width).zip(blocks) {
                let g: [f32; F] = std::array::from_fn(|k| g[level * F + k]);
                for (row, w) in r.iter().zip(w) {
                    let d = &mut dst[row - offset];
                    for k in 0..F {
                        d[k] += w * g[k];
                    }
                }
            }
        }
    });
    out
}

fn encode_backward_any(geometry: &HashGeometry, positions: &[f32], grad: &[f32]) -> Vec<f32> {
    let (levels, f) = (geometry.levels.len(), geometry.features);
    let width = levels * f;
    let mut out = par_zeros(geometry.table_rows() * f);
    level_slices(geometry, &mut out).into_par_iter().enumerate().for_each(|(level, dst)| {
        let offset = geometry.levels[level].offset;
        for (p, g) in positions.chunks_exact(3).zip(grad.chunks_exact(width)) {
            let u = geometry.normalise([p[0], p[1], p[2]]);
            let (rows, weights) = geometry.corners(level, u);
            let g = &g[level * f..(level + 1) * f];
            for (row, w) in rows.iter().zip(weights) {
                let at = (row - offset) * f;
                for k in 0..f {
                    dst[at + k] += w * g[k];
                }
            }
        }
    });
    out
}

/// The host implementation on any backend: read back, compute, upload.
fn encode_on<B: Backend>(table: FloatTensor<B>, positions: FloatTensor<B>, geometry: &HashGeometry) -> FloatTensor<B> {
    let device = table.device();
    let n = dims2::<B>(&positions)[0];
    let out = encode_host(geometry, &read_f32::<B>(table), &read_f32::<B>(positions));
    write_f32::<B>(out, [n, geometry.levels.len() * geometry.features], &device)
}

fn encode_backward_on<B: Backend>(
    positions: FloatTensor<B>,
    grad: FloatTensor<B>,
    geometry: &HashGeometry,
) -> FloatTensor<B> {
    let device = grad.device();
    let out = encode_backward_host(geometry, &read_f32::<B>(positions), &read_f32::<B>(grad));
    write_f32::<B>(out, [geometry.table_rows(), geometry.features], &device)
}

impl HashEncodeOps for burn::backend::Flex {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self> {
        // Flex keeps its tensors in host memory: read the table in place (it is the largest
        // input, and a parameter, so reading it back would copy it every step).
        let width = geometry.levels.len() * geometry.features;
        match (flex_f32(&table), flex_f32(&positions)) {
            (Some(t), Some(p)) => {
                let out = encode_host(&geometry, t, p);
                FlexTensor::from_data(TensorData::new(out, [p.len() / 3, width]))
            }
            _ => encode_on::<Self>(table, positions, &geometry),
        }
    }

    fn hash_encode_backward(
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
        _mode: AtomicAdd,
    ) -> FloatTensor<Self> {
        match (flex_f32(&positions), flex_f32(&grad)) {
            (Some(p), Some(g)) => {
                let out = encode_backward_host(&geometry, p, g);
                FlexTensor::from_data(TensorData::new(out, [geometry.table_rows(), geometry.features]))
            }
            _ => encode_backward_on::<Self>(positions, grad, &geometry),
        }
    }

    fn hash_encode_position_backward(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self> {
        match (flex_f32(&table), flex_f32(&positions), flex_f32(&grad)) {
            (Some(t), Some(p), Some(g)) => {
                let out = encode_position_grad_host(&geometry, t, p, g);
                FlexTensor::from_data(TensorData::new(out, [p.len() / 3, 3]))
            }
            _ => position_backward_on::<Self>(table, positions, grad, &geometry),
        }
    }
}

/// `NdArray`: the host code on a copy of the data.
impl HashEncodeOps for burn::backend::NdArray {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self> {
        encode_on::<Self>(table, positions, &geometry)
    }

    fn hash_encode_backward(
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
        _mode: AtomicAdd,
    ) -> FloatTensor<Self> {
        encode_backward_on::<Self>(positions, grad, &geometry)
    }

    fn hash_encode_position_backward(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self> {
        position_backward_on::<Self>(table, positions, grad, &geometry)
    }
}

/// `Cube`: the CubeCL kernels (the host code for a dtype other than `f32`).
impl HashEncodeOps for burn_cubecl::CubeBackend {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self> {
        if all_f32(&[&table, &positions]) {
            cube::hash_encode::forward(table, positions, &geometry)
        } else {
            encode_on::<Self>(table, positions, &geometry)
        }
    }

    fn hash_encode_backward(
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
        mode: AtomicAdd,
    ) -> FloatTensor<Self> {
        if all_f32(&[&positions, &grad]) {
            cube::hash_encode::backward(positions, grad, &geometry, mode)
        } else {
            encode_backward_on::<Self>(positions, grad, &geometry)
        }
    }

    /// On the host (read back, computed, uploaded): only pose refinement asks for it.
    fn hash_encode_position_backward(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self> {
        position_backward_on::<Self>(table, positions, grad, &geometry)
    }
}

/// The backward step: the table's gradient from the output's, and the positions' when they
/// are tracked (pose refinement).
#[derive(Debug)]
struct HashEncodeBackward;

impl<B: HashEncodeOps> Backward<B, 2> for HashEncodeBackward {
    /// The table, the positions and the geometry.
    type State = (FloatTensor<B>, FloatTensor<B>, HashGeometry);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let (table, positions, geometry) = ops.state;
        let grad = grads.consume::<B>(&ops.node);
        let [table_node, positions_node] = ops.parents;
        if let Some(node) = positions_node {
            let d = B::hash_encode_position_backward(table, positions.clone(), grad.clone(), geometry.clone());
            grads.register::<B>(node.id, d);
        }
        if let Some(node) = table_node {
            grads.register::<B>(node.id, B::hash_encode_backward(positions, grad, geometry, AtomicAdd::Auto));
        }
    }
}

impl<B: HashEncodeOps, C: CheckpointStrategy> HashEncodeOps for Autodiff<B, C> {
    fn hash_encode(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self> {
        match HashEncodeBackward.prepare::<C>([table.node(), positions.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (t, p) = (table.into_primitive(), positions.into_primitive());
                let out = B::hash_encode(t.clone(), p.clone(), geometry.clone());
                prep.finish((t, p, geometry), out)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(B::hash_encode(table.into_primitive(), positions.into_primitive(), geometry))
            }
        }
    }

    fn hash_encode_backward(
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
        mode: AtomicAdd,
    ) -> FloatTensor<Self> {
        let (positions, grad) = (<Self as AutodiffBackend>::inner(positions), <Self as AutodiffBackend>::inner(grad));
        <Self as AutodiffBackend>::from_inner(B::hash_encode_backward(positions, grad, geometry, mode))
    }

    fn hash_encode_position_backward(
        table: FloatTensor<Self>,
        positions: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        geometry: HashGeometry,
    ) -> FloatTensor<Self> {
        let inner = <Self as AutodiffBackend>::inner;
        <Self as AutodiffBackend>::from_inner(B::hash_encode_position_backward(
            inner(table),
            inner(positions),
            inner(grad),
            geometry,
        ))
    }
}
