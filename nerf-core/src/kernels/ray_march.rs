//! Occupancy-grid ray marching as a backend extension (instant-ngp §4; nerfacc's
//! `ray_marching`), so that on a GPU the samples are made where the field reads them: the
//! rays go up (36 bytes a ray) and the positions never come back.
//!
//! The packed layout needs each ray's sample count before any sample is written, so marching
//! is two passes over the rays, as in nerfacc:
//!
//! 1. **count** ([`ray_march_count`]): each ray walks its steps (`models/ngp/ray_marcher.rs`:
//!    clipped to `[near, far]` and the box, steps of `step`, the midpoint kept where the
//!    occupancy grid is set, at most `max_samples`) and returns how many it keeps. The host
//!    reads these `R` counts back (4 bytes a ray), applies the batch's sample budget and takes
//!    their prefix sums: `ray_start`;
//! 2. **fill** ([`ray_march_fill`]): each ray walks the same steps again and writes its first
//!    `ray_start[r+1] − ray_start[r]` kept samples at `ray_start[r]`: positions `[S, 3]`, `t`
//!    and `δ` `[S, 2]` (the composite's layout) and the ray index `[S]`.
//!
//! Early termination is a third op, [`ray_transmittance_count`]: from the densities of a
//! gradient-free pass over the filled samples, how many of each ray's samples come before the
//! transmittance falls below `ε` (always a prefix of the ray). Those counts are a new
//! `ray_start`, and a second fill writes exactly the samples that survive: no compaction pass.
//!
//! | backend | implementation |
//! |---|---|
//! | `Flex`, `NdArray` | the host walk ([`BoundedRay::walk_skipping`], empty runs skipped), across threads |
//! | `Cube` (wgpu, CUDA) | CubeCL kernels, a unit per ray ([`cube::ray_march`]) |
//!
//! The ops produce no gradients (sample positions are not differentiated), so there is no
//! `Autodiff` implementation: they run on the inner device ([`Tensor::inner`]).
//! Bounded scenes only: an unbounded (contracted) model marches on the host.
//!
//! [`cube::ray_march`]: crate::kernels::cube::ray_march

// `NdArray` is deprecated upstream but still one of the project's backends; the macro's
// generated dispatch names it outside any item an attribute could cover.
#![allow(deprecated)]

use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, Dispatch, TensorMetadata, backend_extension};
use burn::prelude::*;
use nerf_data::Aabb;
use rayon::prelude::*;

use crate::kernels::cube;
use crate::kernels::host::read_f32;
use crate::models::ngp::empty_blocks::EmptyBlocks;
use crate::models::ngp::occupancy_grid::{OccupancyGrid, cell_index};
use crate::models::ngp::ray_marcher::{BoundedRay, kept_before_opaque};

/// Values per ray in the rays tensor: origin (3), direction (3), near, far, jitter.
pub const RAY_WIDTH: usize = 9;

/// Rays per task on the CPU.
const RAYS_PER_TASK: usize = 64;

/// What the marcher needs of a bounded model: the box, the occupancy grid's bits and the
/// step.
#[derive(Debug, Clone, PartialEq)]
pub struct MarchGrid {
    pub aabb: Aabb,
    /// Cells per axis.
    pub resolution: usize,
    /// [`OccupancyGrid::occupied_bits`].
    pub bits: Vec<u32>,
    /// World length of one step (at least `1e-6`).
    pub step: f32,
    /// Samples kept per ray at most.
    pub max_samples: usize,
    /// The grid's empty blocks, which the host walk steps over (`models/ngp/empty_blocks.rs`).
    pub blocks: EmptyBlocks,
}

impl MarchGrid {
    /// The marcher's view of `grid`.
    pub fn new(grid: &OccupancyGrid, step: f32, max_samples: usize) -> Self {
        Self {
            aabb: grid.aabb,
            resolution: grid.resolution,
            bits: grid.occupied_bits(),
            step: step.max(1e-6),
            max_samples,
            blocks: grid.blocks().clone(),
        }
    }

    /// Ray `r` of `rays` walked as [`BoundedRay::walk`], skipping the empty blocks, with at most
    /// `cap` samples handed to `emit`; returns how many it kept.
    fn walk(&self, rays: &[f32], r: usize, cap: usize, emit: impl FnMut([f32; 3], f32, f32)) -> usize {
        let occupied = |p| self.is_occupied(p);
        let clear = |p, u, x| self.blocks.clear_until(p, u, x);
        ray_at(rays, r).walk_skipping(&self.aabb, self.step, cap, occupied, clear, emit)
    }

    /// Whether `p` lies in an occupied cell (as [`OccupancyGrid::is_occupied`]).
    pub fn is_occupied(&self, p: [f32; 3]) -> bool {
        cell_index(&self.aabb, self.resolution, p).is_some_and(|c| (self.bits[c / 32] >> (c % 32)) & 1 == 1)
    }
}

/// Marching as a backend extension (see the module doc).
#[backend_extension(Flex, NdArray, Cube, Fusion: cfg(feature = "fusion"))]
pub trait RayMarchOps: Backend {
    /// `rays` `[R, 9]` → `[R]`: the samples each ray keeps (as `f32`: exact below 2²⁴).
    #[fusion(dtype = rays, shape = Shape::new([rays[0]]))]
    fn ray_march_count(rays: FloatTensor<Self>, grid: MarchGrid) -> FloatTensor<Self>;

    /// The first `ray_start.len() − 1` rays of `rays` `[R, 9]`, each writing its first
    /// `ray_start[r+1] − ray_start[r]` kept samples → positions `[S, 3]`, `t` and `δ` `[S, 2]`,
    /// ray `[S]` (as `f32`).
    #[fusion(meta = fill_meta)]
    fn ray_march_fill(
        rays: FloatTensor<Self>,
        grid: MarchGrid,
        ray_start: Vec<usize>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);

    /// `sigma` `[S]` and `t_delta` `[S, 2]` of packed samples → `[R]`: how many of each ray's
    /// samples early termination keeps ([`kept_before_opaque`]).
    #[fusion(dtype = sigma, shape = Shape::new([ray_start.len().saturating_sub(1)]))]
    fn ray_transmittance_count(
        sigma: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        ray_start: Vec<usize>,
        epsilon: f32,
    ) -> FloatTensor<Self>;
}

/// Under Burn's fusion, [`RayMarchOps::ray_march_fill`]'s outputs as the stream records them
/// before the kernel runs: their sizes follow from `ray_start` alone.
#[cfg(feature = "fusion")]
#[allow(clippy::ptr_arg)] // the macro hands ordinary arguments over borrowed as they are declared
fn fill_meta(
    rays: &burn::backend::fusion::custom::TensorSpec,
    _grid: &MarchGrid,
    ray_start: &Vec<usize>,
) -> (
    burn::backend::fusion::custom::TensorSpec,
    burn::backend::fusion::custom::TensorSpec,
    burn::backend::fusion::custom::TensorSpec,
) {
    use burn::backend::fusion::custom::TensorSpec;
    let s = ray_start.last().copied().unwrap_or(0);
    (
        TensorSpec::new(Shape::new([s, 3]), rays.dtype),
        TensorSpec::new(Shape::new([s, 2]), rays.dtype),
        TensorSpec::new(Shape::new([s]), rays.dtype),
    )
}

/// Samples made on the device: [`ray_march_fill`]'s outputs and the layout they follow.
#[derive(Debug, Clone)]
pub struct DeviceSamples {
    /// `[S, 3]` world positions.
    pub positions: Tensor<2>,
    /// `[S, 2]` each sample's `t` and `δ` (the packed composite's layout).
    pub t_delta: Tensor<2>,
    /// `[S]` the ray each sample belongs to (as `f32`).
    pub ray: Tensor<1>,
    /// `[rays + 1]`: ray `r` owns samples `ray_start[r]..ray_start[r + 1]` (on the host).
    pub ray_start: Vec<usize>,
}

impl DeviceSamples {
    /// Rays marched.
    pub fn rays(&self) -> usize {
        self.ray_start.len().saturating_sub(1)
    }

    /// Samples held.
    pub fn len(&self) -> usize {
        self.ray_start.last().copied().unwrap_or(0)
    }

    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// The rays tensor `[R, 9]` the ops read, on `device`.
pub fn rays_tensor(
    origins: &[f32],
    directions: &[f32],
    near: &[f32],
    far: &[f32],
    jitter: &[f32],
    device: &Device,
) -> Tensor<2> {
    let r = near.len();
    let mut v = Vec::with_capacity(r * RAY_WIDTH);
    for i in 0..r {
        v.extend_from_slice(&origins[i * 3..i * 3 + 3]);
        v.extend_from_slice(&directions[i * 3..i * 3 + 3]);
        v.extend_from_slice(&[near[i], far[i], jitter[i]]);
    }
    Tensor::from_data(TensorData::new(v, [r, RAY_WIDTH]), device)
}

/// The samples each ray of `rays` `[R, 9]` keeps (see the module doc).
pub fn ray_march_count(rays: Tensor<2>, grid: &MarchGrid) -> Vec<usize> {
    read_counts(Tensor::from_dispatch(Dispatch::ray_march_count(rays.into_dispatch(), grid.clone())))
}

/// `ray_start` of the first rays of `counts` that a batch of at most `budget` samples marches
/// (`0`: all of them): rays are added while fewer than `budget` samples are packed, so the ray
/// that crosses it is kept (as [`march`](crate::models::ngp::march) does).
pub fn starts_within_budget(counts: &[usize], budget: usize) -> Vec<usize> {
    let mut starts = Vec::with_capacity(counts.len() + 1);
    starts.push(0);
    for &c in counts {
        let packed = starts[starts.len() - 1];
        if budget > 0 && packed >= budget {
            break;
        }
        starts.push(packed + c);
    }
    starts
}

/// Writes the samples of `ray_start` (see the module doc).
pub fn ray_march_fill(rays: Tensor<2>, grid: &MarchGrid, ray_start: Vec<usize>) -> DeviceSamples {
    let (positions, t_delta, ray) = Dispatch::ray_march_fill(rays.into_dispatch(), grid.clone(), ray_start.clone());
    DeviceSamples {
        positions: Tensor::from_dispatch(positions),
        t_delta: Tensor::from_dispatch(t_delta),
        ray: Tensor::from_dispatch(ray),
        ray_start,
    }
}

/// How many of each ray's samples early termination keeps, from densities `sigma` `[S]`.
pub fn ray_transmittance_count(sigma: Tensor<1>, t_delta: Tensor<2>, ray_start: &[usize], epsilon: f32) -> Vec<usize> {
    read_counts(Tensor::from_dispatch(Dispatch::ray_transmittance_count(
        sigma.into_dispatch(),
        t_delta.into_dispatch(),
        ray_start.to_vec(),
        epsilon,
    )))
}

/// A counts tensor `[R]` (whole numbers held as `f32`) read back to the host.
fn read_counts(counts: Tensor<1>) -> Vec<usize> {
    counts.into_data().convert::<f32>().iter::<f32>().map(|c| c as usize).collect()
}

/// Ray `r` of the rays' values `[R · 9]`.
fn ray_at(rays: &[f32], r: usize) -> BoundedRay {
    let v = &rays[r * RAY_WIDTH..(r + 1) * RAY_WIDTH];
    BoundedRay { origin: [v[0], v[1], v[2]], direction: [v[3], v[4], v[5]], near: v[6], far: v[7], jitter: v[8] }
}

/// Counts on the host: `[R]`.
pub fn count_host(rays: &[f32], grid: &MarchGrid) -> Vec<f32> {
    (0..rays.len() / RAY_WIDTH)
        .into_par_iter()
        .with_min_len(RAYS_PER_TASK)
        .map(|r| grid.walk(rays, r, grid.max_samples, |_, _, _| {}) as f32)
        .collect()
}

/// Fill on the host: positions `[S · 3]`, `t` and `δ` `[S · 2]`, ray `[S]`.
pub fn fill_host(rays: &[f32], grid: &MarchGrid, ray_start: &[usize]) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let s = ray_start.last().copied().unwrap_or(0);
    let (mut positions, mut t_delta, mut ray) = (vec![0f32; s * 3], vec![0f32; s * 2], vec![0f32; s]);
    // Split the outputs at the rays' starts, so each ray owns its slices.
    let mut tasks = Vec::with_capacity(ray_start.len().saturating_sub(1));
    let (mut p_rest, mut td_rest, mut r_rest) = (positions.as_mut_slice(), t_delta.as_mut_slice(), ray.as_mut_slice());
    for r in 0..ray_start.len().saturating_sub(1) {
        let n = ray_start[r + 1] - ray_start[r];
        let (p, rest) = p_rest.split_at_mut(n * 3);
        p_rest = rest;
        let (td, rest) = td_rest.split_at_mut(n * 2);
        td_rest = rest;
        let (rr, rest) = r_rest.split_at_mut(n);
        r_rest = rest;
        tasks.push((r, p, td, rr));
    }
    tasks.into_par_iter().with_min_len(RAYS_PER_TASK).for_each(|(r, p, td, rr)| {
        let mut i = 0;
        grid.walk(rays, r, rr.len(), |q, t, delta| {
            p[i * 3..i * 3 + 3].copy_from_slice(&q);
            td[i * 2] = t;
            td[i * 2 + 1] = delta;
            rr[i] = r as f32;
            i += 1;
        });
    });
    (positions, t_delta, ray)
}

/// Early-termination counts on the host: `[R]`.
pub fn transmittance_count_host(sigma: &[f32], t_delta: &[f32], ray_start: &[usize], epsilon: f32) -> Vec<f32> {
    (0..ray_start.len().saturating_sub(1))
        .into_par_iter()
        .with_min_len(RAYS_PER_TASK)
        .map(|r| {
            let samples = (ray_start[r]..ray_start[r + 1]).map(|i| (sigma[i], t_delta[i * 2 + 1]));
            kept_before_opaque(samples, epsilon) as f32
        })
        .collect()
}

fn tensor_on<B: Backend>(values: Vec<f32>, shape: Vec<usize>, device: &B::Device) -> FloatTensor<B> {
    B::float_from_data(TensorData::new(values, shape), device)
}

fn count_on<B: Backend>(rays: FloatTensor<B>, grid: &MarchGrid) -> FloatTensor<B> {
    let device = rays.device();
    let counts = count_host(&read_f32::<B>(rays), grid);
    let r = counts.len();
    tensor_on::<B>(counts, vec![r], &device)
}

fn fill_on<B: Backend>(
    rays: FloatTensor<B>,
    grid: &MarchGrid,
    ray_start: &[usize],
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let device = rays.device();
    let (p, td, r) = fill_host(&read_f32::<B>(rays), grid, ray_start);
    let s = r.len();
    (
        tensor_on::<B>(p, vec![s, 3], &device),
        tensor_on::<B>(td, vec![s, 2], &device),
        tensor_on::<B>(r, vec![s], &device),
    )
}

fn transmittance_on<B: Backend>(
    sigma: FloatTensor<B>,
    t_delta: FloatTensor<B>,
    ray_start: &[usize],
    epsilon: f32,
) -> FloatTensor<B> {
    let device = sigma.device();
    let counts = transmittance_count_host(&read_f32::<B>(sigma), &read_f32::<B>(t_delta), ray_start, epsilon);
    let r = counts.len();
    tensor_on::<B>(counts, vec![r], &device)
}

/// The CPU backends: the host walk on the tensors' data (Flex's and NdArray's alike: the
/// marcher reads each ray's nine values once, so reading Flex's memory in place gains nothing).
macro_rules! host_ray_march {
    ($($backend:ty),+) => {$(
        impl RayMarchOps for $backend {
            fn ray_march_count(rays: FloatTensor<Self>, grid: MarchGrid) -> FloatTensor<Self> {
                count_on::<Self>(rays, &grid)
            }

            fn ray_march_fill(
                rays: FloatTensor<Self>,
                grid: MarchGrid,
                ray_start: Vec<usize>,
            ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
                fill_on::<Self>(rays, &grid, &ray_start)
            }

            fn ray_transmittance_count(
                sigma: FloatTensor<Self>,
                t_delta: FloatTensor<Self>,
                ray_start: Vec<usize>,
                epsilon: f32,
            ) -> FloatTensor<Self> {
                transmittance_on::<Self>(sigma, t_delta, &ray_start, epsilon)
            }
        }
    )+};
}

host_ray_march!(burn::backend::Flex, burn::backend::NdArray);

/// `Cube`: the CubeCL kernels (the host code for a dtype other than `f32`).
impl RayMarchOps for burn_cubecl::CubeBackend {
    fn ray_march_count(rays: FloatTensor<Self>, grid: MarchGrid) -> FloatTensor<Self> {
        if cube::all_f32(&[&rays]) { cube::ray_march::count(rays, &grid) } else { count_on::<Self>(rays, &grid) }
    }

    fn ray_march_fill(
        rays: FloatTensor<Self>,
        grid: MarchGrid,
        ray_start: Vec<usize>,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        if cube::all_f32(&[&rays]) {
            cube::ray_march::fill(rays, &grid, &ray_start)
        } else {
            fill_on::<Self>(rays, &grid, &ray_start)
        }
    }

    fn ray_transmittance_count(
        sigma: FloatTensor<Self>,
        t_delta: FloatTensor<Self>,
        ray_start: Vec<usize>,
        epsilon: f32,
    ) -> FloatTensor<Self> {
        if cube::all_f32(&[&sigma, &t_delta]) {
            cube::ray_march::transmittance_count(sigma, t_delta, &ray_start, epsilon)
        } else {
            transmittance_on::<Self>(sigma, t_delta, &ray_start, epsilon)
        }
    }
}
