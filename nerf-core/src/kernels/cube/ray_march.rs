//! Occupancy-grid ray marching (`kernels/ray_march.rs`) as CubeCL kernels, one unit per ray:
//!
//! - count: the ray's walk ([`BoundedRay::walk`]), counting the steps whose midpoint lies in
//!   an occupied cell, up to `max_samples`;
//! - fill: the same walk, writing the first `ray_start[r+1] − ray_start[r]` kept samples from
//!   `ray_start[r]` on;
//! - transmittance count: how many of the ray's samples come before its transmittance falls
//!   below `ε`.
//!
//! The walk's arithmetic follows the host's step for step (the unit direction, the box
//! interval axis by axis, `s += step`, the midpoint clamped to the exit, the cell by
//! truncation), so on lavapipe the kernels keep the same samples at the same positions as the
//! host marcher. The occupancy grid is uploaded as bits (32 cells a word).
//!
//! [`BoundedRay::walk`]: crate::models::ngp::ray_marcher::BoundedRay::walk

use burn::tensor::{DType, Shape};
use burn_cubecl::kernel::into_contiguous;
use burn_cubecl::ops::numeric::zeros_client;
use burn_cubecl::tensor::CubeTensor;
use cubecl::prelude::*;

use super::{buffer, launch_dims, upload};
use crate::kernels::ray_march::{MarchGrid, RAY_WIDTH};

// The kernels index the rays buffer with the literal 9.
const _: () = assert!(RAY_WIDTH == 9);

/// A ray ready to walk: origin, unit direction, `‖d‖`, the first step and the exit (world
/// lengths along the unit direction); `live` is false where it misses the box.
#[derive(CubeType)]
struct Walk {
    o0: f32,
    o1: f32,
    o2: f32,
    u0: f32,
    u1: f32,
    u2: f32,
    norm: f32,
    s: f32,
    s1: f32,
    live: bool,
}

/// One axis of the box interval: `(lo, hi)` narrowed by the slab `[min, max]`, and whether the
/// ray can still hit the box (a ray parallel to the slab must start inside it).
#[cube]
fn slab(o: f32, u: f32, min: f32, max: f32, lo: f32, hi: f32) -> (f32, f32, bool) {
    let mut l = lo;
    let mut h = hi;
    let mut inside = true;
    if f32::abs(u) < 1e-12 {
        if o < min || o > max {
            inside = false;
        }
    } else {
        let t0 = (min - o) / u;
        let t1 = (max - o) / u;
        l = f32::max(l, f32::min(t0, t1));
        h = f32::min(h, f32::max(t0, t1));
    }
    (l, h, inside)
}

/// `params`: the box's min (3) and max (3), the step.
#[cube]
fn start_walk(rays: &[f32], r: usize, params: &[f32]) -> Walk {
    let o0 = rays[r * 9];
    let o1 = rays[r * 9 + 1];
    let o2 = rays[r * 9 + 2];
    let d0 = rays[r * 9 + 3];
    let d1 = rays[r * 9 + 4];
    let d2 = rays[r * 9 + 5];
    let norm = f32::max(f32::sqrt(d0 * d0 + d1 * d1 + d2 * d2), 1e-12);
    let u0 = d0 / norm;
    let u1 = d1 / norm;
    let u2 = d2 / norm;
    // ±f32::MAX for the host's ±∞: no axis of a unit direction is parallel to all three slabs.
    let (lo, hi, in0) = slab(o0, u0, params[0], params[3], -3.402_823_5e38, 3.402_823_5e38);
    let (lo, hi, in1) = slab(o1, u1, params[1], params[4], lo, hi);
    let (lo, hi, in2) = slab(o2, u2, params[2], params[5], lo, hi);
    let step = params[6];
    let s0 = f32::max(lo, rays[r * 9 + 6] * norm);
    let s1 = f32::min(hi, rays[r * 9 + 7] * norm);
    let s = s0 + rays[r * 9 + 8] * step;
    Walk { o0, o1, o2, u0, u1, u2, norm, s, s1, live: in0 && in1 && in2 && lo <= hi }
}

/// The step from `s`: its midpoint clamped to the exit (`t` along the unit direction) and the
/// point there.
#[cube]
fn midpoint(w: &Walk, s: f32, step: f32) -> (f32, f32, f32, f32) {
    let mid = f32::min(s + 0.5 * step, w.s1);
    (mid, w.o0 + mid * w.u0, w.o1 + mid * w.u1, w.o2 + mid * w.u2)
}

/// One axis of a grid cell: the cell along that axis, or `res` (outside the box).
#[cube]
#[allow(clippy::manual_range_contains)] // a `#[cube]` function has no `RangeInclusive`
fn cell_axis(p: f32, min: f32, max: f32, res: u32) -> u32 {
    let u = (p - min) / (max - min);
    let mut i = res;
    // As the host's `(0.0..=1.0).contains(&u)`: NaN is outside.
    if u >= 0.0 && u <= 1.0 {
        i = u32::min(u32::cast_from(u * f32::cast_from(res)), res - 1);
    }
    i
}

/// Whether `p` lies in an occupied cell of the `res³` grid (`bits`: 32 cells a word).
#[cube]
fn occupied(p0: f32, p1: f32, p2: f32, params: &[f32], bits: &[u32], res: u32) -> bool {
    let i0 = cell_axis(p0, params[0], params[3], res);
    let i1 = cell_axis(p1, params[1], params[4], res);
    let i2 = cell_axis(p2, params[2], params[5], res);
    let mut hit = false;
    if i0 < res && i1 < res && i2 < res {
        let c = i0 + res * (i1 + res * i2);
        hit = ((bits[usize::cast_from(c / 32)] >> (c % 32)) & 1) == 1;
    }
    hit
}

/// `sizes`: the grid's resolution, `max_samples`.
#[cube(launch)]
fn count_kernel(rays: &[f32], params: &[f32], bits: &[u32], sizes: &[u32], counts: &mut [f32]) {
    let n = rays.len() / 9;
    if ABSOLUTE_POS >= n {
        terminate!();
    }
    let r = ABSOLUTE_POS;
    let res = sizes[0];
    let cap = sizes[1];
    let step = params[6];
    let w = start_walk(rays, r, params);
    let mut kept = 0u32;
    if w.live {
        let mut s = w.s;
        while s < w.s1 && kept < cap {
            let (_, p0, p1, p2) = midpoint(&w, s, step);
            if occupied(p0, p1, p2, params, bits, res) {
                kept += 1;
            }
            s += step;
        }
    }
    counts[r] = f32::cast_from(kept);
}

#[cube(launch)]
#[allow(clippy::too_many_arguments)]
fn fill_kernel(
    rays: &[f32],
    params: &[f32],
    bits: &[u32],
    sizes: &[u32],
    ray_start: &[u32],
    positions: &mut [f32],
    t_delta: &mut [f32],
    ray: &mut [f32],
) {
    let n = ray_start.len() - 1;
    if ABSOLUTE_POS >= n {
        terminate!();
    }
    let r = ABSOLUTE_POS;
    let res = sizes[0];
    let start = ray_start[r];
    let cap = ray_start[r + 1] - start;
    let step = params[6];
    let w = start_walk(rays, r, params);
    let mut kept = 0u32;
    if w.live {
        let mut s = w.s;
        while s < w.s1 && kept < cap {
            let (mid, p0, p1, p2) = midpoint(&w, s, step);
            if occupied(p0, p1, p2, params, bits, res) {
                let i = usize::cast_from(start + kept);
                positions[i * 3] = p0;
                positions[i * 3 + 1] = p1;
                positions[i * 3 + 2] = p2;
                t_delta[i * 2] = mid / w.norm;
                t_delta[i * 2 + 1] = f32::min(step, w.s1 - s);
                ray[i] = f32::cast_from(r);
                kept += 1;
            }
            s += step;
        }
    }
}

/// `epsilon` as a one-value buffer.
#[cube(launch)]
fn transmittance_kernel(sigma: &[f32], t_delta: &[f32], ray_start: &[u32], epsilon: &[f32], counts: &mut [f32]) {
    let n = ray_start.len() - 1;
    if ABSOLUTE_POS >= n {
        terminate!();
    }
    let r = ABSOLUTE_POS;
    let start = usize::cast_from(ray_start[r]);
    let end = usize::cast_from(ray_start[r + 1]);
    let eps = epsilon[0];
    let mut optical = 0.0f32;
    let mut kept = 0u32;
    let mut i = start;
    while i < end && f32::exp(0.0 - optical) >= eps {
        optical += f32::max(sigma[i], 0.0) * t_delta[i * 2 + 1];
        kept += 1;
        i += 1;
    }
    counts[r] = f32::cast_from(kept);
}

/// The grid's small buffers: the box and step (`f32`), the bits, the resolution and cap (`u32`).
struct GridBuffers {
    params: CubeTensor,
    bits: CubeTensor,
    sizes: CubeTensor,
}

fn grid_buffers(like: &CubeTensor, grid: &MarchGrid) -> GridBuffers {
    let (a, b) = (grid.aabb.min, grid.aabb.max);
    let params = [a[0], a[1], a[2], b[0], b[1], b[2], grid.step];
    let sizes = [grid.resolution as u32, grid.max_samples.min(u32::MAX as usize) as u32];
    // A grid of fewer than 32 cells still has one word; an empty bit list one zero word.
    let bits = if grid.bits.is_empty() { vec![0u32] } else { grid.bits.clone() };
    GridBuffers {
        params: upload(like, &params, DType::F32),
        bits: upload(like, &bits, DType::U32),
        sizes: upload(like, &sizes, DType::U32),
    }
}

fn starts_u32(ray_start: &[usize]) -> Vec<u32> {
    ray_start.iter().map(|&s| u32::try_from(s).expect("fewer than 2³² packed samples")).collect()
}

/// `[R]` counts of `rays` `[R, 9]`.
pub fn count(rays: CubeTensor, grid: &MarchGrid) -> CubeTensor {
    let rays = into_contiguous(rays);
    let client = rays.client.clone();
    let n = rays.meta.shape()[0];
    let counts = zeros_client(client.clone(), rays.device.clone(), Shape::new([n]), DType::F32);
    if n == 0 {
        return counts;
    }
    let g = grid_buffers(&rays, grid);
    let (cube_count, cube_dim) = launch_dims(&client, n);
    count_kernel::launch(
        &client,
        cube_count,
        cube_dim,
        buffer(&rays),
        buffer(&g.params),
        buffer(&g.bits),
        buffer(&g.sizes),
        buffer(&counts),
    );
    counts
}

/// Positions `[S, 3]`, `t` and `δ` `[S, 2]` and ray `[S]` of the first `ray_start.len() − 1` rays.
pub fn fill(rays: CubeTensor, grid: &MarchGrid, ray_start: &[usize]) -> (CubeTensor, CubeTensor, CubeTensor) {
    let rays = into_contiguous(rays);
    let client = rays.client.clone();
    let device = rays.device.clone();
    let n = ray_start.len().saturating_sub(1);
    let s = ray_start.last().copied().unwrap_or(0);
    let positions = zeros_client(client.clone(), device.clone(), Shape::new([s, 3]), DType::F32);
    let t_delta = zeros_client(client.clone(), device.clone(), Shape::new([s, 2]), DType::F32);
    let ray = zeros_client(client.clone(), device, Shape::new([s]), DType::F32);
    if n == 0 || s == 0 {
        return (positions, t_delta, ray);
    }
    let g = grid_buffers(&rays, grid);
    let starts = upload(&rays, &starts_u32(ray_start), DType::U32);
    let (cube_count, cube_dim) = launch_dims(&client, n);
    fill_kernel::launch(
        &client,
        cube_count,
        cube_dim,
        buffer(&rays),
        buffer(&g.params),
        buffer(&g.bits),
        buffer(&g.sizes),
        buffer(&starts),
        buffer(&positions),
        buffer(&t_delta),
        buffer(&ray),
    );
    (positions, t_delta, ray)
}

/// `[R]` early-termination counts of `sigma` `[S]` with `t_delta` `[S, 2]`.
pub fn transmittance_count(sigma: CubeTensor, t_delta: CubeTensor, ray_start: &[usize], epsilon: f32) -> CubeTensor {
    let (sigma, t_delta) = (into_contiguous(sigma), into_contiguous(t_delta));
    let client = sigma.client.clone();
    let n = ray_start.len().saturating_sub(1);
    let counts = zeros_client(client.clone(), sigma.device.clone(), Shape::new([n]), DType::F32);
    if n == 0 || ray_start[n] == 0 {
        return counts;
    }
    let starts = upload(&sigma, &starts_u32(ray_start), DType::U32);
    let eps = upload(&sigma, &[epsilon], DType::F32);
    let (cube_count, cube_dim) = launch_dims(&client, n);
    transmittance_kernel::launch(
        &client,
        cube_count,
        cube_dim,
        buffer(&sigma),
        buffer(&t_delta),
        buffer(&starts),
        buffer(&eps),
        buffer(&counts),
    );
    counts
}
