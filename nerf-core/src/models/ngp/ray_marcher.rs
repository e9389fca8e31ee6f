//! Ray marching with empty-space skipping (instant-ngp §4; nerfacc's `ray_marching`), on the CPU.
//!
//! Each ray `o + t·d` is clipped to `[near, far]` and to the scene box, then walked in steps of
//! fixed world length `step` (the same along every ray, so `δᵢ = step` and the samples per ray
//! follow the geometry). A ray's first step starts at a random fraction of `step` in training
//! (stratified jitter) and at 0 at evaluation. The sample is the step's midpoint; it is kept
//! only where the occupancy grid (if any) says the cell is occupied, and at most `max_samples`
//! are kept per ray.
//!
//! With a [`SceneContraction`] (unbounded scenes) rays are not clipped to the box: they run
//! from `near` outwards in steps uniform in contracted space (world length `step · max(1, ‖y‖∞²)`,
//! see `contraction.rs`) until their contracted point nears the box's boundary, `far` unused;
//! the positions are then contracted ones (the field's inputs), `t` and `δ` stay in the world.
//!
//! The result is **packed** ("compacted"): the kept samples of all rays one after another,
//! with `ray_start[r]..ray_start[r + 1]` the samples of ray `r`. Rays with no samples are
//! allowed (they render as background).

use nerf_data::{Aabb, RayBatchCpu};
use rayon::prelude::*;

use crate::models::ngp::contraction::SceneContraction;
use crate::models::ngp::occupancy_grid::OccupancyGrid;
use nerf_data::Rng;

/// Options of [`march`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MarchOptions {
    /// World length of one step.
    pub step: f32,
    /// Samples kept per ray at most.
    pub max_samples: usize,
    /// Stop adding rays once this many samples are packed (the ray that crosses it is kept);
    /// `0` = no budget. The training batch's sample budget (instant-ngp keeps samples per
    /// batch fixed, not rays).
    pub sample_budget: usize,
    /// Unbounded scenes: march in the contracted space of this contraction (see the module doc).
    pub contraction: Option<SceneContraction>,
    /// Unbounded scenes: instant-ngp's cone stepping, a world step of at least
    /// `cone_angle · distance` from the origin (0: the contracted step alone).
    pub cone_angle: f32,
}

/// Packed samples of a ray batch.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PackedSamples {
    /// `[rays + 1]`: ray `r` owns samples `ray_start[r]..ray_start[r + 1]`.
    pub ray_start: Vec<usize>,
    /// `[samples · 3]` world positions.
    pub positions: Vec<f32>,
    /// `[samples]` the ray parameter `t` of each sample (`o + t·d`, `d` unnormalised).
    pub t: Vec<f32>,
    /// `[samples]` world length of each sample's interval.
    pub delta: Vec<f32>,
    /// `[samples]` the ray each sample belongs to.
    pub ray: Vec<usize>,
    /// `[samples]` each sample's midpoint along its ray in marching units: world distance
    /// from the origin on a bounded ray, distance in contracted space (steps of `step`, from
    /// the ray's first step) on an unbounded one. Only differences along one ray mean
    /// anything (the distortion loss's `s`, `render/distortion.rs`).
    pub s: Vec<f32>,
    /// `[samples]` each sample's interval in the units of `s`.
    pub ds: Vec<f32>,
}

impl PackedSamples {
    /// Rays marched.
    pub fn rays(&self) -> usize {
        self.ray_start.len().saturating_sub(1)
    }

    /// Samples kept.
    pub fn len(&self) -> usize {
        self.t.len()
    }

    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.t.is_empty()
    }

    /// Most samples on one ray.
    pub fn max_per_ray(&self) -> usize {
        self.ray_start.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0)
    }

    /// The samples for which `keep` is true, still packed by ray (same rays).
    pub fn filter(&self, keep: &[bool]) -> PackedSamples {
        let mut out = PackedSamples { ray_start: vec![0], ..Default::default() };
        for r in 0..self.rays() {
            for i in self.ray_start[r]..self.ray_start[r + 1] {
                if keep[i] {
                    out.positions.extend_from_slice(&self.positions[i * 3..i * 3 + 3]);
                    out.t.push(self.t[i]);
                    out.delta.push(self.delta[i]);
                    out.ray.push(r);
                    if !self.s.is_empty() {
                        out.s.push(self.s[i]);
                        out.ds.push(self.ds[i]);
                    }
                }
            }
            out.ray_start.push(out.t.len());
        }
        out
    }
}

/// The world-distance interval where a ray (unit direction `u`) is inside `aabb`, if any.
pub fn box_interval(o: [f32; 3], u: [f32; 3], aabb: &Aabb) -> Option<(f32, f32)> {
    let (mut lo, mut hi) = (f32::NEG_INFINITY, f32::INFINITY);
    for a in 0..3 {
        if u[a].abs() < 1e-12 {
            if o[a] < aabb.min[a] || o[a] > aabb.max[a] {
                return None;
            }
            continue;
        }
        let (t0, t1) = ((aabb.min[a] - o[a]) / u[a], (aabb.max[a] - o[a]) / u[a]);
        lo = lo.max(t0.min(t1));
        hi = hi.min(t0.max(t1));
    }
    (lo <= hi).then_some((lo, hi))
}

/// Rays per task of [`march`]'s threads.
const RAYS_PER_TASK: usize = 16;

/// Marches `rays` through `aabb`, skipping cells `grid` marks empty (see the module doc).
///
/// Rays are marched on rayon's threads, in blocks: without a sample budget one block of every
/// ray; with one, blocks about as large as the budget still needs at the samples per ray seen
/// so far, so that little is marched past the ray that crosses it. Each task packs its rays
/// alone and the tasks are appended in ray order: the result (and what is drawn from `rng`,
/// one jitter per ray marched) is the one a single thread marching ray after ray gives.
pub fn march(
    rays: &RayBatchCpu,
    aabb: &Aabb,
    grid: Option<&OccupancyGrid>,
    options: MarchOptions,
    rng: Option<&mut Rng>,
) -> PackedSamples {
    let n = rays.len();
    let jitter = peek_jitters(n, rng.as_deref());
    let budget = options.sample_budget;
    let full = |out: &PackedSamples| budget > 0 && out.len() >= budget;
    let mut out = PackedSamples { ray_start: vec![0], ..Default::default() };
    let mut next = 0;
    while next < n && !full(&out) {
        let block = if budget == 0 {
            n - next
        } else if out.is_empty() {
            4 * RAYS_PER_TASK * rayon::current_num_threads()
        } else {
            let per_ray = out.len() as f64 / out.rays() as f64;
            ((budget - out.len()) as f64 / per_ray * 1.1).ceil() as usize + RAYS_PER_TASK
        };
        let end = next + block.max(RAYS_PER_TASK).min(n - next);
        let firsts: Vec<usize> = (next..end).step_by(RAYS_PER_TASK).collect();
        let parts: Vec<PackedSamples> = firsts
            .into_par_iter()
            .map(|first| {
                let mut part = PackedSamples { ray_start: vec![0], ..Default::default() };
                for r in first..(first + RAYS_PER_TASK).min(end) {
                    march_ray(&mut part, rays, r, jitter[r], aabb, grid, options);
                    part.ray_start.push(part.len());
                }
                part
            })
            .collect();
        for part in &parts {
            for k in 0..part.rays() {
                if full(&out) {
                    break;
                }
                let (a, b) = (part.ray_start[k], part.ray_start[k + 1]);
                out.positions.extend_from_slice(&part.positions[a * 3..b * 3]);
                out.t.extend_from_slice(&part.t[a..b]);
                out.delta.extend_from_slice(&part.delta[a..b]);
                out.ray.extend_from_slice(&part.ray[a..b]);
                out.s.extend_from_slice(&part.s[a..b]);
                out.ds.extend_from_slice(&part.ds[a..b]);
                out.ray_start.push(out.len());
            }
        }
        next = end;
    }
    if let Some(g) = rng {
        for _ in 0..out.rays() {
            g.uniform();
        }
    }
    out
}

/// Ray `r` of `rays` (first step at `jitter` of a step), its kept samples pushed onto `out`.
fn march_ray(
    out: &mut PackedSamples,
    rays: &RayBatchCpu,
    r: usize,
    jitter: f32,
    aabb: &Aabb,
    grid: Option<&OccupancyGrid>,
    options: MarchOptions,
) {
    let o = [rays.origins[r * 3], rays.origins[r * 3 + 1], rays.origins[r * 3 + 2]];
    let d = [rays.directions[r * 3], rays.directions[r * 3 + 1], rays.directions[r * 3 + 2]];
    if let Some(c) = &options.contraction {
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
        let u = d.map(|v| v / norm);
        march_contracted(out, r, o, u, rays.near[r] * norm, norm, jitter, c, grid, options);
    } else {
        let ray = BoundedRay { origin: o, direction: d, near: rays.near[r], far: rays.far[r], jitter };
        let occupied = |p: [f32; 3]| grid.is_none_or(|g| g.is_occupied(p));
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
        // A bounded ray skips the grid's empty runs (`empty_blocks.rs`); a contracted one does
        // not walk a line in the grid's space.
        let clear = |p, u, x| grid.map_or(x, |g| g.blocks().clear_until(p, u, x));
        ray.walk_skipping(aabb, options.step.max(1e-6), options.max_samples, occupied, clear, |p, t, delta| {
            out.positions.extend_from_slice(&p);
            out.t.push(t);
            out.delta.push(delta);
            out.ray.push(r);
            out.s.push(t * norm);
            out.ds.push(delta);
        });
    }
}

/// The jitters a marcher draws from `rng` for `rays` rays, one uniform per ray in ray order,
/// without drawing them (from a copy of `rng`: a marcher draws only for the rays it marches,
/// which a sample budget may cut short, and takes them afterwards); all 0 without `rng`.
pub fn peek_jitters(rays: usize, rng: Option<&Rng>) -> Vec<f32> {
    match rng {
        Some(g) => {
            let mut g = g.clone();
            (0..rays).map(|_| g.uniform() as f32).collect()
        }
        None => vec![0.0; rays],
    }
}

/// One ray of a bounded scene, as [`march`] walks it (the device marcher of
/// `kernels/ray_march.rs` walks the same steps).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundedRay {
    pub origin: [f32; 3],
    /// Not necessarily unit: `t` is the parameter of `origin + t·direction`.
    pub direction: [f32; 3],
    pub near: f32,
    pub far: f32,
    /// The first step's offset as a fraction of `step` (0 at evaluation).
    pub jitter: f32,
}

impl BoundedRay {
    /// Walks the ray through `aabb` in steps of `step` (already at least 1e-6), handing each
    /// kept sample (position, `t`, `δ`) to `emit`, at most `cap`; returns how many it kept.
    pub fn walk(
        &self,
        aabb: &Aabb,
        step: f32,
        cap: usize,
        occupied: impl Fn([f32; 3]) -> bool,
        emit: impl FnMut([f32; 3], f32, f32),
    ) -> usize {
        self.walk_skipping(aabb, step, cap, occupied, |_, _, x| x, emit)
    }

    /// [`walk`](Self::walk) that skips the occupancy test of the steps an unoccupied sample
    /// says are empty too: `clear(p, u, x)` for a sample at distance `x` (position `p`, unit
    /// direction `u`) is a distance below which every midpoint lies in an unoccupied cell
    /// ([`EmptyBlocks::clear_until`]; `x` itself when nothing is known). Each step is still
    /// taken (`s += step`), so the samples are the walk's, float for float.
    ///
    /// [`EmptyBlocks::clear_until`]: crate::models::ngp::empty_blocks::EmptyBlocks::clear_until
    pub fn walk_skipping(
        &self,
        aabb: &Aabb,
        step: f32,
        cap: usize,
        occupied: impl Fn([f32; 3]) -> bool,
        clear: impl Fn([f32; 3], [f32; 3], f32) -> f32,
        mut emit: impl FnMut([f32; 3], f32, f32),
    ) -> usize {
        let (o, d) = (self.origin, self.direction);
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
        let u = d.map(|v| v / norm);
        let Some((b0, b1)) = box_interval(o, u, aabb) else { return 0 };
        let s0 = b0.max(self.near * norm);
        let s1 = b1.min(self.far * norm);
        let mut kept = 0;
        let mut s = s0 + self.jitter * step;
        while s < s1 && kept < cap {
            let mid = (s + 0.5 * step).min(s1);
            let p = [o[0] + mid * u[0], o[1] + mid * u[1], o[2] + mid * u[2]];
            if occupied(p) {
                emit(p, mid / norm, step.min(s1 - s));
                kept += 1;
                s += step;
            } else {
                let until = clear(p, u, mid);
                s += step;
                while s < s1 && s + 0.5 * step < until {
                    s += step;
                }
            }
        }
        kept
    }
}

/// One ray of [`march`] in contracted space, from world distance `s0` along unit direction `u`.
#[allow(clippy::too_many_arguments)]
fn march_contracted(
    out: &mut PackedSamples,
    r: usize,
    o: [f32; 3],
    u: [f32; 3],
    s0: f32,
    norm: f32,
    jitter: f32,
    c: &SceneContraction,
    grid: Option<&OccupancyGrid>,
    options: MarchOptions,
) {
    let step = options.step.max(1e-6);
    let end = c.end_norm(step);
    let at = |s: f32| [o[0] + s * u[0], o[1] + s * u[1], o[2] + s * u[2]];
    let mut s = s0 + jitter * c.world_step(at(s0), step).max(options.cone_angle * s0);
    let mut kept = 0;
    // The sample's distance in contracted space: one `step` per contracted step taken (more
    // where the cone's step is the longer one).
    let mut contracted = 0.0;
    while kept < options.max_samples {
        let contracted_step = c.world_step(at(s), step);
        let dt = contracted_step.max(options.cone_angle * s);
        let ds = step * dt / contracted_step;
        let mid = s + 0.5 * dt;
        let p = at(mid);
        if c.norm(p) >= end {
            break;
        }
        let q = c.contract(p);
        if grid.is_none_or(|g| g.is_occupied(q)) {
            out.positions.extend_from_slice(&q);
            out.t.push(mid / norm);
            out.delta.push(dt);
            out.ray.push(r);
            out.s.push(contracted + 0.5 * ds);
            out.ds.push(ds);
            kept += 1;
        }
        s += dt;
        contracted += ds;
    }
}

/// Keeps each ray's samples up to (and including) the first whose transmittance *before* it
/// drops below `epsilon` is reached: early ray termination from densities `sigma` `[samples]`.
/// `epsilon = 0` keeps everything.
pub fn transmittance_mask(samples: &PackedSamples, sigma: &[f32], epsilon: f32) -> Vec<bool> {
    let mut keep = vec![true; samples.len()];
    if epsilon <= 0.0 {
        return keep;
    }
    for r in 0..samples.rays() {
        let (start, end) = (samples.ray_start[r], samples.ray_start[r + 1]);
        let kept = kept_before_opaque((start..end).map(|i| (sigma[i], samples.delta[i])), epsilon);
        keep[start + kept..end].iter_mut().for_each(|k| *k = false);
    }
    keep
}

/// The first round's samples per ray of [`transmittance_mask_in_rounds`].
pub const FIRST_ROUND: usize = 8;

/// [`transmittance_mask`] without the density of every marched sample: the densities come
/// from `density` (positions `[n · 3]` → `[n]`) in rounds, each the next samples of the rays
/// still transparent (`FIRST_ROUND` each, doubling every round, as instant-ngp's renderer
/// grows its steps per round while rays terminate). A ray's densities are asked for only up
/// to its termination (and at most one round past it), so a ray that meets a surface costs
/// what it keeps, not what the occupancy grid let through. The mask equals
/// `transmittance_mask(samples, σ, epsilon)` with all densities: the same suffix rule,
/// applied as the densities arrive.
pub fn transmittance_mask_in_rounds(
    samples: &PackedSamples,
    mut density: impl FnMut(&[f32]) -> Vec<f32>,
    epsilon: f32,
) -> Vec<bool> {
    let n_rays = samples.rays();
    let mut keep = vec![true; samples.len()];
    if epsilon <= 0.0 {
        return keep;
    }
    // Per ray: the next sample to read and the optical depth before it.
    let mut next: Vec<usize> = samples.ray_start[..n_rays].to_vec();
    let mut optical = vec![0.0f32; n_rays];
    let mut alive: Vec<usize> = (0..n_rays).filter(|&r| samples.ray_start[r + 1] > samples.ray_start[r]).collect();
    let mut round = FIRST_ROUND;
    while !alive.is_empty() {
        let spans: Vec<(usize, usize)> =
            alive.iter().map(|&r| (next[r], (next[r] + round).min(samples.ray_start[r + 1]))).collect();
        let positions: Vec<f32> =
            spans.iter().flat_map(|&(a, b)| samples.positions[a * 3..b * 3].iter().copied()).collect();
        let sigma = density(&positions);
        let mut offset = 0;
        let mut still = Vec::with_capacity(alive.len());
        for (&r, &(a, b)) in alive.iter().zip(&spans) {
            let end = samples.ray_start[r + 1];
            let mut terminated = false;
            for i in a..b {
                if (-optical[r]).exp() < epsilon {
                    keep[i..end].iter_mut().for_each(|k| *k = false);
                    terminated = true;
                    break;
                }
                optical[r] += sigma[offset + i - a].max(0.0) * samples.delta[i];
            }
            offset += b - a;
            next[r] = b;
            if !terminated && b < end {
                still.push(r);
            }
        }
        alive = still;
        round *= 2;
    }
    keep
}

/// How many of one ray's samples (density and length `(σ, δ)`, in order) early termination
/// keeps: those before the first whose transmittance before it is below `epsilon`. What it
/// drops is always a suffix of the ray (optical depth only grows).
pub fn kept_before_opaque(samples: impl Iterator<Item = (f32, f32)>, epsilon: f32) -> usize {
    let mut optical = 0.0f32;
    let mut kept = 0;
    for (sigma, delta) in samples {
        if (-optical).exp() < epsilon {
            break;
        }
        optical += sigma.max(0.0) * delta;
        kept += 1;
    }
    kept
}

#[cfg(test)]
mod tests {
    use super::*;

    fn one_ray(o: [f32; 3], d: [f32; 3], near: f32, far: f32) -> RayBatchCpu {
        RayBatchCpu {
            origins: o.to_vec(),
            directions: d.to_vec(),
            near: vec![near],
            far: vec![far],
            colors: vec![0.0; 3],
            background: vec![1.0; 3],
            image: vec![0],
        }
    }

    #[test]
    fn steps_cover_the_box_interval_only() {
        // A ray along +x from x = −3 with |d| = 2 crosses [−1, 1]³ for world s ∈ [2, 4].
        let rays = one_ray([-3.0, 0.1, 0.2], [2.0, 0.0, 0.0], 0.0, 10.0);
        let p = march(
            &rays,
            &Aabb::cube(1.0),
            None,
            MarchOptions { step: 0.25, max_samples: 100, sample_budget: 0, contraction: None, cone_angle: 0.0 },
            None,
        );
        assert_eq!(p.len(), 8);
        assert_eq!(p.ray_start, vec![0, 8]);
        for (i, t) in p.t.iter().enumerate() {
            let s = 2.0 + 0.25 * (i as f32 + 0.5);
            assert!((t * 2.0 - s).abs() < 1e-5, "{t}");
            assert!((p.positions[i * 3] - (-3.0 + s)).abs() < 1e-5);
            assert!((p.delta[i] - 0.25).abs() < 1e-6);
        }
        // near/far clip too: t ∈ [1.25, 1.5] is s ∈ [2.5, 3].
        let clipped = march(
            &one_ray([-3.0, 0.1, 0.2], [2.0, 0.0, 0.0], 1.25, 1.5),
            &Aabb::cube(1.0),
            None,
            MarchOptions { step: 0.25, max_samples: 100, sample_budget: 0, contraction: None, cone_angle: 0.0 },
            None,
        );
        assert_eq!(clipped.len(), 2);
        // A ray missing the box has no samples.
        let miss = march(
            &one_ray([-3.0, 2.0, 0.0], [1.0, 0.0, 0.0], 0.0, 10.0),
            &Aabb::cube(1.0),
            None,
            MarchOptions { step: 0.25, max_samples: 100, sample_budget: 0, contraction: None, cone_angle: 0.0 },
            None,
        );
        assert_eq!(miss.ray_start, vec![0, 0]);
    }

    #[test]
    fn skipping_keeps_exactly_the_samples_in_occupied_cells() {
        let aabb = Aabb::cube(1.0);
        let mut grid = OccupancyGrid::new(8, aabb, 0.5, 0.9);
        let mut rng = Rng::new(2, 3);
        let q = grid.query(&mut rng, 1, 0.0);
        let sigma: Vec<f32> = q
            .points
            .chunks_exact(3)
            .map(|p| if p[0] * p[0] + p[1] * p[1] + p[2] * p[2] < 0.4 { 5.0 } else { 0.0 })
            .collect();
        grid.apply(&q, &sigma);
        let mut rays = RayBatchCpu::default();
        for _ in 0..50 {
            let o = [rng.uniform_in(-0.5, 0.5) as f32, rng.uniform_in(-0.5, 0.5) as f32, 3.0];
            rays.origins.extend_from_slice(&o);
            rays.directions.extend_from_slice(&[
                rng.uniform_in(-0.2, 0.2) as f32,
                rng.uniform_in(-0.2, 0.2) as f32,
                -1.0,
            ]);
            rays.near.push(0.5);
            rays.far.push(6.0);
        }
        let opts = MarchOptions { step: 0.05, max_samples: 1000, sample_budget: 0, contraction: None, cone_angle: 0.0 };
        let dense = march(&rays, &aabb, None, opts, None);
        let sparse = march(&rays, &aabb, Some(&grid), opts, None);
        let want: Vec<bool> = dense.positions.chunks_exact(3).map(|p| grid.is_occupied([p[0], p[1], p[2]])).collect();
        assert_eq!(sparse, dense.filter(&want));
        assert!(sparse.len() < dense.len() && !sparse.is_empty());
    }

    #[test]
    fn skipping_empty_blocks_keeps_every_sample_of_the_plain_walk_and_tests_fewer_steps() {
        use std::cell::Cell;
        // A 64³ grid over a box that is not a cube, occupied in a ball and a few scattered
        // cells (blocks of 8³ that are empty, full and partly set). The oracle: the walk that
        // tests every step.
        let aabb = Aabb { min: [-1.5, -1.0, -0.75], max: [1.5, 1.0, 0.75] };
        let mut grid = OccupancyGrid::new(64, aabb, 0.5, 0.9);
        let mut rng = Rng::new(9, 1);
        let corners: Vec<[f32; 3]> = (0..grid.cells()).map(|c| grid.cell_corner(c)).collect();
        grid.set_occupied(|c| {
            let p = corners[c];
            p[0] * p[0] + p[1] * p[1] + p[2] * p[2] < 0.2 || rng.uniform() < 2e-4
        });
        let blocks = grid.blocks();
        assert!(blocks.occupied_blocks() > 0 && blocks.occupied_blocks() < 512);
        let cell: [f32; 3] = std::array::from_fn(|a| (aabb.max[a] - aabb.min[a]) / 64.0);
        let (mut tested_plain, mut tested_skipping, mut kept) = (0, 0, 0);
        for i in 0..4000 {
            // Random rays; rays along an axis on block faces exactly; and rays that run almost
            // along a block face, crossing it slowly (positions rounded on both sides of it).
            let (origin, direction) = if i % 4 >= 2 {
                let a = i % 3;
                let sign = if (i / 4) % 2 == 0 { 1.0 } else { -1.0 };
                let tilt = if i % 4 == 2 { 1e-6 * sign } else { 0.0 };
                let d: [f32; 3] = std::array::from_fn(|b| if b == a { sign } else { tilt });
                let mut o: [f32; 3] = std::array::from_fn(|b| aabb.min[b] + cell[b] * (8 * ((i / 8) % 8)) as f32);
                o[a] = -3.0 * sign;
                (o, d)
            } else {
                let o: [f32; 3] = std::array::from_fn(|_| rng.uniform_in(-4.0, 4.0) as f32);
                let d: [f32; 3] = std::array::from_fn(|a| rng.uniform_in(-1.0, 1.0) as f32 - 0.2 * o[a]);
                (o, d)
            };
            let step = [0.01, 0.0117, 0.037][i % 3];
            let ray = BoundedRay { origin, direction, near: 0.0, far: 20.0, jitter: rng.uniform() as f32 };
            let (plain_tests, skip_tests) = (Cell::new(0), Cell::new(0));
            let (mut plain, mut skipping) = (Vec::new(), Vec::new());
            let plain_occupied = |p| {
                plain_tests.set(plain_tests.get() + 1);
                grid.is_occupied(p)
            };
            ray.walk(&aabb, step, 1000, plain_occupied, |p, t, d| plain.push((p, t, d)));
            let skip_occupied = |p| {
                skip_tests.set(skip_tests.get() + 1);
                grid.is_occupied(p)
            };
            let clear = |p, u, x| blocks.clear_until(p, u, x);
            ray.walk_skipping(&aabb, step, 1000, skip_occupied, clear, |p, t, d| skipping.push((p, t, d)));
            assert_eq!(skipping, plain, "ray {i}");
            tested_plain += plain_tests.get();
            tested_skipping += skip_tests.get();
            kept += plain.len();
        }
        assert!(kept > 10_000, "the rays cross occupied cells: {kept} samples");
        // The tests of unoccupied steps, which skipping is for.
        let (empty_plain, empty_skipping) = (tested_plain - kept, tested_skipping - kept);
        assert!(empty_skipping * 2 < empty_plain, "{empty_skipping} empty steps tested against {empty_plain}");
    }

    #[test]
    fn budget_and_max_samples_cap_the_batch() {
        let mut rays = RayBatchCpu::default();
        for _ in 0..10 {
            rays.origins.extend_from_slice(&[0.0, 0.0, 3.0]);
            rays.directions.extend_from_slice(&[0.0, 0.0, -1.0]);
            rays.near.push(0.0);
            rays.far.push(10.0);
        }
        let p = march(
            &rays,
            &Aabb::cube(1.0),
            None,
            MarchOptions { step: 0.1, max_samples: 7, sample_budget: 20, contraction: None, cone_angle: 0.0 },
            None,
        );
        assert_eq!(p.rays(), 3, "rays stop once 20 samples are packed");
        assert_eq!(p.max_per_ray(), 7);
    }

    #[test]
    fn the_threaded_march_is_the_one_ray_after_ray_march() {
        // The oracle: one thread, ray after ray, each jitter drawn as its ray is marched.
        fn sequential(rays: &RayBatchCpu, grid: &OccupancyGrid, options: MarchOptions, rng: &mut Rng) -> PackedSamples {
            let mut out = PackedSamples { ray_start: vec![0], ..Default::default() };
            for r in 0..rays.len() {
                if options.sample_budget > 0 && out.len() >= options.sample_budget {
                    break;
                }
                let jitter = rng.uniform() as f32;
                let ray = BoundedRay {
                    origin: [rays.origins[r * 3], rays.origins[r * 3 + 1], rays.origins[r * 3 + 2]],
                    direction: [rays.directions[r * 3], rays.directions[r * 3 + 1], rays.directions[r * 3 + 2]],
                    near: rays.near[r],
                    far: rays.far[r],
                    jitter,
                };
                ray.walk(
                    &grid.aabb,
                    options.step,
                    options.max_samples,
                    |p| grid.is_occupied(p),
                    |p, t, d| {
                        let norm = rays.directions[r * 3..r * 3 + 3].iter().map(|v| v * v).sum::<f32>().sqrt();
                        out.positions.extend_from_slice(&p);
                        out.t.push(t);
                        out.delta.push(d);
                        out.ray.push(r);
                        out.s.push(t * norm.max(1e-12));
                        out.ds.push(d);
                    },
                );
                out.ray_start.push(out.len());
            }
            out
        }
        let aabb = Aabb::cube(1.0);
        let mut grid = OccupancyGrid::new(8, aabb, 0.5, 0.9);
        let mut rng = Rng::new(4, 4);
        grid.set_occupied(|_| rng.uniform() < 0.5);
        let mut rays = RayBatchCpu::default();
        for i in 0..3000 {
            // Rays of very different lengths (some miss), so blocks mis-guess how many rays the
            // budget still needs.
            let o = [rng.uniform_in(-0.5, 0.5) as f32, rng.uniform_in(-0.5, 0.5) as f32, 3.0];
            let spread = if i % 3 == 0 { 2.0 } else { 0.3 };
            rays.origins.extend_from_slice(&o);
            rays.directions.extend_from_slice(&[
                rng.uniform_in(-spread, spread) as f32,
                rng.uniform_in(-spread, spread) as f32,
                -1.0,
            ]);
            rays.near.push(0.5);
            rays.far.push(if i % 4 == 0 { 2.5 } else { 6.0 });
        }
        for budget in [0, 1, 700, 5_000, 40_000, 10_000_000] {
            let options =
                MarchOptions { step: 0.02, max_samples: 90, sample_budget: budget, contraction: None, cone_angle: 0.0 };
            let (mut a, mut b) = (Rng::new(8, 1), Rng::new(8, 1));
            let threaded = march(&rays, &aabb, Some(&grid), options, Some(&mut a));
            let want = sequential(&rays, &grid, options, &mut b);
            assert!(want.rays() > 0 && (budget == 0 || budget > want.len() || want.rays() < rays.len()));
            assert_eq!(threaded, want, "budget {budget}");
            assert_eq!(a, b, "budget {budget}: one jitter drawn per ray marched");
        }
    }

    #[test]
    fn early_termination_stops_after_transmittance_falls() {
        let p = PackedSamples {
            ray_start: vec![0, 4, 6],
            positions: vec![0.0; 18],
            t: vec![0.0; 6],
            delta: vec![1.0; 6],
            ray: vec![0, 0, 0, 0, 1, 1],
            ..Default::default()
        };
        // Ray 0: T before samples = 1, e^-1, e^-11 (< 1e-4), … ; ray 1 stays transparent.
        let keep = transmittance_mask(&p, &[1.0, 10.0, 1.0, 1.0, 0.0, 0.0], 1e-4);
        assert_eq!(keep, vec![true, true, false, false, true, true]);
        assert!(transmittance_mask(&p, &[1.0, 10.0, 1.0, 1.0, 0.0, 0.0], 0.0).iter().all(|k| *k));
    }

    #[test]
    fn rounds_keep_what_all_densities_keep_and_ask_for_fewer() {
        // Rays of 0..300 samples through a made-up density (a wall at a ray-dependent depth,
        // fog elsewhere): the mask in rounds is the full mask, and far fewer densities were
        // asked for than marched.
        let mut p = PackedSamples { ray_start: vec![0], ..Default::default() };
        let mut rng = Rng::new(6, 2);
        for r in 0..200 {
            let k = (rng.uniform() * 300.0) as usize;
            for i in 0..k {
                p.positions.extend_from_slice(&[i as f32, r as f32, 0.0]);
                p.t.push(i as f32);
                p.delta.push(0.05);
                p.ray.push(r);
            }
            p.ray_start.push(p.t.len());
        }
        let field = |q: &[f32]| -> f32 { if q[0] > 20.0 + (q[1] % 40.0) { 80.0 } else { 0.3 } };
        let all: Vec<f32> = p.positions.chunks_exact(3).map(field).collect();
        for eps in [1e-4, 0.3, 0.0] {
            let mut asked = 0;
            let rounds = transmittance_mask_in_rounds(
                &p,
                |q| {
                    asked += q.len() / 3;
                    q.chunks_exact(3).map(field).collect()
                },
                eps,
            );
            assert_eq!(rounds, transmittance_mask(&p, &all, eps), "ε {eps}");
            if eps > 0.0 {
                let kept = rounds.iter().filter(|k| **k).count();
                assert!(asked < 3 * kept && asked < p.len() / 2, "ε {eps}: {asked} asked, {kept} kept of {}", p.len());
            }
        }
    }

    #[test]
    fn cone_stepping_grows_the_inner_steps_with_distance() {
        // Outer box [−4, 4]³ (inner [−2, 2]³), step 0.1; from x = −1.9 along +x, |d| = 1.
        let outer = Aabb::cube(4.0);
        let c = SceneContraction::new(&outer);
        let ray = one_ray([-1.9, 0.0, 0.0], [1.0, 0.0, 0.0], 0.0, 1.0);
        let plain =
            MarchOptions { step: 0.1, max_samples: 10_000, sample_budget: 0, contraction: Some(c), cone_angle: 0.0 };
        let cone = MarchOptions { cone_angle: 0.1, ..plain };
        let (a, b) = (march(&ray, &outer, None, plain, None), march(&ray, &outer, None, cone, None));
        // Each step is the longer of the contracted step and 0.1 · the distance from the origin.
        let mut start = 0.0f32;
        for (i, (t, d)) in b.t.iter().zip(&b.delta).enumerate() {
            let want = c.world_step([-1.9 + start, 0.0, 0.0], 0.1).max(0.1 * start);
            assert!((d - want).abs() < 1e-4 * want.max(1.0), "step {i}: {d} vs {want}");
            assert!((t - (start + 0.5 * d)).abs() < 1e-3 * start.max(1.0), "{t}");
            start += d;
        }
        assert!(b.len() < a.len() && b.len() > 10, "{} against {}", b.len(), a.len());
        // The contracted distance advances by each step's contracted length.
        for i in 1..b.len() {
            let gap = b.s[i] - b.s[i - 1];
            assert!((gap - 0.5 * (b.ds[i] + b.ds[i - 1])).abs() < 1e-4, "{gap}");
        }
    }

    #[test]
    fn contracted_rays_leave_the_box_and_step_evenly_in_contracted_space() {
        // Outer box [−4, 4]³: inner box [−2, 2]³. A ray from the centre along +x, |d| = 2.
        let outer = Aabb::cube(4.0);
        let c = SceneContraction::new(&outer);
        let opts =
            MarchOptions { step: 0.1, max_samples: 10_000, sample_budget: 0, contraction: Some(c), cone_angle: 0.0 };
        let p = march(&one_ray([0.0, 0.3, -0.2], [2.0, 0.0, 0.0], 0.0, 1.0), &outer, None, opts, None);
        // Inside the inner box: world steps of 0.1 (20 of them to x = 2), positions unchanged.
        assert!((p.delta[0] - 0.1).abs() < 1e-6 && (p.positions[0] - 0.05).abs() < 1e-6);
        assert!((p.t[0] * 2.0 - 0.05).abs() < 1e-6, "t is the world parameter of the unscaled d");
        // Beyond it the world steps grow and the contracted ones stay at most one step (0.1) apart.
        let xs: Vec<f32> = p.positions.chunks_exact(3).map(|q| q[0]).collect();
        assert!(p.delta.windows(2).all(|w| w[1] >= w[0] - 1e-6), "world steps never shrink");
        assert!(p.delta.last().copied().unwrap_or(0.0) > 10.0, "far samples are long: {:?}", p.delta.last());
        assert!(xs.windows(2).all(|w| w[1] > w[0] && w[1] - w[0] < 0.11), "contracted steps ≤ one step");
        // The ray ends one contracted step from the boundary (‖y‖∞ = h/step = 20), far unused.
        let last = *xs.last().expect("samples");
        assert!(last < 4.0 && last > 4.0 - 2.0 * 0.1 * 2.0, "{last}");
        // y and z are contracted by the same factor as x.
        let q = &p.positions[p.positions.len() - 3..];
        assert!((q[1] / q[0] - 0.3 / (p.t[p.t.len() - 1] * 2.0)).abs() < 1e-3);
        // Samples cover both halves: about 20 inner and 20 outer steps (1/step contracted steps
        // across each half, in units of h).
        assert!((35..=45).contains(&p.len()), "{}", p.len());
    }
}
