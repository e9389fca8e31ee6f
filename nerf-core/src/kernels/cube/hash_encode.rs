//! The hash encoding (`kernels/hash_encode.rs`) as CubeCL kernels: positions and table on the
//! device, the features written there, nothing read back.
//!
//! - forward: one unit per (point, level): the point's cell at that level, its 8 corner rows
//!   (dense index or spatial hash, as [`HashGeometry::vertex_row`]) and trilinear weights (as
//!   [`HashGeometry::corners`]), the `F` blended features written at `unit · F` (the output's
//!   row-major `[N, L·F]` layout is exactly `(point · L + level) · F`);
//! - backward: the same units, each adding `w · ∂L/∂h` into its 8 corner rows of the zeroed
//!   table gradient: the float atomic add where the adapter has it, else a compare-and-swap
//!   loop on the bits ([`AtomicAdd`]). Atomics make the sum's order, and so its last bits, vary
//!   from run to run (the CPU implementations are deterministic).
//!
//! The arithmetic follows the host code step for step (normalise and clamp, scale, truncate,
//! clamp the cell, weights as `w₀·w₁·w₂`, corners in bit order), so the two agree to rounding.

use burn::tensor::{DType, Shape};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::{empty_device_dtype, zeros_client};
use burn_cubecl::tensor::CubeTensor;
use cubecl::prelude::*;

use super::{buffer, launch_dims, native_atomics, upload};
use crate::encoding::HashGeometry;
use crate::kernels::AtomicAdd;

/// `u32` words per level in the level table: resolution, rows, first row, dense (0 or 1).
const LEVEL_WORDS: usize = 4;

/// A point's cell at one level: the lower corner's vertex and the fractions along each axis.
#[derive(CubeType)]
struct Cell {
    i0: u32,
    i1: u32,
    i2: u32,
    f0: f32,
    f1: f32,
    f2: f32,
}

/// One axis: the clamped unit coordinate scaled to `res` cells, its cell and fraction.
#[cube]
fn axis(p: f32, lo: f32, hi: f32, res: u32) -> (u32, f32) {
    let x = f32::clamp((p - lo) / (hi - lo), 0.0, 1.0) * f32::cast_from(res);
    // `x ≥ 0`: the cast truncates, which is the floor; the far face belongs to the last cell.
    let mut i = u32::cast_from(x);
    if i >= res {
        i = res - 1;
    }
    (i, x - f32::cast_from(i))
}

#[cube]
fn cell(positions: &[f32], bounds: &[f32], point: usize, res: u32) -> Cell {
    let (i0, f0) = axis(positions[point * 3], bounds[0], bounds[3], res);
    let (i1, f1) = axis(positions[point * 3 + 1], bounds[1], bounds[4], res);
    let (i2, f2) = axis(positions[point * 3 + 2], bounds[2], bounds[5], res);
    Cell { i0, i1, i2, f0, f1, f2 }
}

/// The trilinear weight of `corner` (bit `a` set: `+1` along axis `a`, weight `frac`).
#[cube]
fn weight(c: &Cell, corner: u32) -> f32 {
    let w0 = select((corner & 1) == 1, c.f0, 1.0 - c.f0);
    let w1 = select(((corner >> 1) & 1) == 1, c.f1, 1.0 - c.f1);
    let w2 = select(((corner >> 2) & 1) == 1, c.f2, 1.0 - c.f2);
    w0 * w1 * w2
}

/// The stacked-table row of `corner`'s vertex at `level`.
#[cube]
fn row(c: &Cell, corner: u32, levels: &[u32], level: usize) -> usize {
    let res = levels[level * 4];
    let rows = levels[level * 4 + 1];
    let offset = levels[level * 4 + 2];
    let v0 = c.i0 + (corner & 1);
    let v1 = c.i1 + ((corner >> 1) & 1);
    let v2 = c.i2 + ((corner >> 2) & 1);
    // The spatial hash with the primes of `encoding/hash_encoding.rs` (u32 products wrap, as
    // there), or on a dense level the vertex's index.
    let mut local = (v0 ^ (v1 * 2_654_435_761u32) ^ (v2 * 805_459_861u32)) % rows;
    if levels[level * 4 + 3] == 1 {
        let n = res + 1;
        local = v0 + n * (v1 + n * v2);
    }
    usize::cast_from(offset + local)
}

#[cube(launch)]
fn forward_kernel(
    table: &[f32],
    positions: &[f32],
    levels: &[u32],
    bounds: &[f32],
    output: &mut [f32],
    #[comptime] num_levels: usize,
    #[comptime] features: usize,
) {
    let points = positions.len() / 3;
    if ABSOLUTE_POS >= points * num_levels {
        terminate!();
    }
    let point = ABSOLUTE_POS / num_levels;
    let level = ABSOLUTE_POS % num_levels;
    let c = cell(positions, bounds, point, levels[level * 4]);
    let mut acc = Array::<f32>::new(features);
    #[unroll]
    for k in 0..features {
        acc[k] = 0.0;
    }
    for corner in 0..8u32 {
        let w = weight(&c, corner);
        let at = row(&c, corner, levels, level) * features;
        #[unroll]
        for k in 0..features {
            acc[k] += w * table[at + k];
        }
    }
    let out = ABSOLUTE_POS * features;
    #[unroll]
    for k in 0..features {
        output[out + k] = acc[k];
    }
}

/// How a unit adds an `f32` into a buffer other units add into too.
#[cube]
trait F32AtomicAdd: Send + Sync + 'static {
    /// What the buffer holds: `f32` itself, or its bits.
    type Proxy: Numeric;

    fn add(cell: &mut Atomic<Self::Proxy>, value: f32);
}

/// The adapter's float atomic add.
#[derive(CubeType)]
struct NativeAdd;

/// A compare-and-swap loop on the bits, for adapters without a float atomic add. It relies on
/// the compare-and-swap reporting the old value equal to the expected one only when it stored
/// (SPIR-V's `OpAtomicCompareExchange`, which naga emits for WGSL's weak one, and CUDA's).
#[derive(CubeType)]
struct CompareExchangeAdd;

#[cube]
impl F32AtomicAdd for NativeAdd {
    type Proxy = f32;

    fn add(cell: &mut Atomic<f32>, value: f32) {
        cell.fetch_add(value);
    }
}

#[cube]
impl F32AtomicAdd for CompareExchangeAdd {
    type Proxy = u32;

    fn add(cell: &mut Atomic<u32>, value: f32) {
        let mut seen = cell.load();
        loop {
            let expected = seen;
            seen = cell.compare_exchange_weak(expected, (f32::from_bits(expected) + value).to_bits());
            if seen == expected {
                break;
            }
        }
    }
}

#[cube(launch)]
fn backward_kernel<A: F32AtomicAdd>(
    positions: &[f32],
    grad: &[f32],
    levels: &[u32],
    bounds: &[f32],
    table_grad: &mut [Atomic<A::Proxy>],
    #[comptime] num_levels: usize,
    #[comptime] features: usize,
) {
    let points = positions.len() / 3;
    if ABSOLUTE_POS >= points * num_levels {
        terminate!();
    }
    let point = ABSOLUTE_POS / num_levels;
    let level = ABSOLUTE_POS % num_levels;
    let c = cell(positions, bounds, point, levels[level * 4]);
    let g = ABSOLUTE_POS * features;
    for corner in 0..8u32 {
        let w = weight(&c, corner);
        let at = row(&c, corner, levels, level) * features;
        #[unroll]
        for k in 0..features {
            let value = w * grad[g + k];
            // Nothing to add (a sample the ray's opacity hides, a corner of weight 0 on a
            // cell face): skip the atomic.
            if value != 0.0 {
                A::add(&mut table_grad[at + k], value);
            }
        }
    }
}

/// The geometry as the kernels read it: the level table and the box, on `like`'s device.
fn geometry_tensors(like: &CubeTensor, geometry: &HashGeometry) -> (CubeTensor, CubeTensor) {
    let levels: Vec<u32> = geometry
        .levels
        .iter()
        .flat_map(|l| [l.resolution as u32, l.rows as u32, l.offset as u32, u32::from(l.dense)])
        .collect();
    debug_assert_eq!(levels.len(), geometry.levels.len() * LEVEL_WORDS);
    let bounds: Vec<f32> = geometry.aabb_min.iter().chain(&geometry.aabb_max).copied().collect();
    (upload(like, &levels, DType::U32), upload(like, &bounds, DType::F32))
}

/// Features `[N, L·F]` of `f32` `positions` `[N, 3]` from `table` `[rows, F]`.
pub fn forward(table: CubeTensor, positions: CubeTensor, geometry: &HashGeometry) -> CubeTensor {
    let (table, positions) = (into_contiguous(table), into_contiguous(positions));
    let client = table.client.clone();
    let (levels, features) = (geometry.levels.len(), geometry.features);
    let n = positions.meta.shape()[0];
    let output =
        empty_device_dtype(client.clone(), table.device.clone(), Shape::new([n, levels * features]), DType::F32);
    let units = n * levels;
    if units == 0 {
        return output;
    }
    let (level_table, bounds) = geometry_tensors(&table, geometry);
    let (cube_count, cube_dim) = launch_dims(&client, units);
    forward_kernel::launch(
        &client,
        cube_count,
        cube_dim,
        buffer(&table),
        buffer(&positions),
        buffer(&level_table),
        buffer(&bounds),
        buffer(&output),
        levels,
        features,
    );
    output
}

/// The table's gradient `[rows, F]` from the features' `grad` `[N, L·F]` (`f32`).
pub fn backward(positions: CubeTensor, grad: CubeTensor, geometry: &HashGeometry, mode: AtomicAdd) -> CubeTensor {
    let (positions, grad) = (into_contiguous(positions), into_contiguous(grad));
    let client = grad.client.clone();
    let (levels, features) = (geometry.levels.len(), geometry.features);
    let table_grad =
        zeros_client(client.clone(), grad.device.clone(), Shape::new([geometry.table_rows(), features]), DType::F32);
    let units = positions.meta.shape()[0] * levels;
    if units == 0 {
        return table_grad;
    }
    let (level_table, bounds) = geometry_tensors(&grad, geometry);
    let (cube_count, cube_dim) = launch_dims(&client, units);
    let launch = if native_atomics(mode, &grad) {
        backward_kernel::launch::<NativeAdd>
    } else {
        backward_kernel::launch::<CompareExchangeAdd>
    };
    launch(
        &client,
        cube_count,
        cube_dim,
        buffer(&positions),
        buffer(&grad),
        buffer(&level_table),
        buffer(&bounds),
        buffer(&table_grad),
        levels,
        features,
    );
    table_grad
}
