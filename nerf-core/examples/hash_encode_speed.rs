//! The fused hash encoding's host implementation (flex, ndarray) alone: forward and backward
//! on the sample pattern of a lego_100 fit (lego-ngp.toml's table: 8 levels, F = 2, 2^17 rows
//! per hashed level), the minimum and median of repeated calls.
//!
//!   cargo run --release --example hash_encode_speed [-- POINTS [REPEATS]]
//!
//! The points: rays from cameras on a sphere of radius 4 around the box, sampled every
//! 0.02 (the auto step) inside a ball of radius 0.7 that stands in for the occupied cells:
//! coherent along a ray, random across rays, as the marcher packs them.

use std::time::Instant;

use nerf_core::encoding::HashEncodingConfig;
use nerf_core::kernels::hash_encode::{encode_backward_host, encode_host};
use nerf_data::Rng;

fn main() {
    let args: Vec<usize> = std::env::args().skip(1).filter_map(|a| a.parse().ok()).collect();
    let points = args.first().copied().unwrap_or(32_768);
    let repeats = args.get(1).copied().unwrap_or(30).max(1);
    let config = HashEncodingConfig::new()
        .with_levels(8)
        .with_features(2)
        .with_log2_table(17)
        .with_base_resolution(16)
        .with_finest_resolution(256)
        .with_aabb_min([-1.5; 3])
        .with_aabb_max([1.5; 3]);
    let geometry = config.init(&burn::prelude::Device::flex()).geometry();
    let mut rng = Rng::new(1, 2);
    let table: Vec<f32> = (0..geometry.table_rows() * geometry.features).map(|_| rng.uniform() as f32).collect();
    let positions = ray_samples(&mut rng, points);
    let width = geometry.levels.len() * geometry.features;
    let grad: Vec<f32> = (0..points * width).map(|_| rng.uniform() as f32 - 0.5).collect();

    let time = |f: &mut dyn FnMut() -> f32| {
        let mut ms: Vec<f64> = (0..repeats)
            .map(|_| {
                let t = Instant::now();
                std::hint::black_box(f());
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        ms.sort_by(f64::total_cmp);
        (ms[0], ms[ms.len() / 2])
    };
    let (fmin, fmed) = time(&mut || encode_host(&geometry, &table, &positions)[0]);
    let (bmin, bmed) = time(&mut || encode_backward_host(&geometry, &positions, &grad)[0]);
    let threads = rayon::current_num_threads();
    let (levels, f) = (geometry.levels.len(), geometry.features);
    println!("hash encode, {points} points, {levels} levels x F {f}, {threads} threads, {repeats} calls");
    println!("forward:  min {fmin:.2} ms, median {fmed:.2} ms ({:.1} M points/s)", points as f64 / fmin / 1e3);
    println!("backward: min {bmin:.2} ms, median {bmed:.2} ms ({:.1} M points/s)", points as f64 / bmin / 1e3);
}

/// `count` sample positions along random rays (see the module doc).
fn ray_samples(rng: &mut Rng, count: usize) -> Vec<f32> {
    let mut out = Vec::with_capacity(count * 3);
    while out.len() < count * 3 {
        let dir = unit(rng);
        let origin = dir.map(|d| 4.0 * d);
        // Aim at a point of the ball, so most rays cross it.
        let aim = unit(rng).map(|a| 0.5 * a);
        let d = unit_of([aim[0] - origin[0], aim[1] - origin[1], aim[2] - origin[2]]);
        let mut t = 3.0 + 0.02 * rng.uniform() as f32;
        while t < 5.0 && out.len() < count * 3 {
            let p: [f32; 3] = std::array::from_fn(|a| origin[a] + t * d[a]);
            if p.iter().map(|c| c * c).sum::<f32>() < 0.49 {
                out.extend_from_slice(&p);
            }
            t += 0.02;
        }
    }
    out
}

fn unit(rng: &mut Rng) -> [f32; 3] {
    unit_of(std::array::from_fn(|_| rng.uniform() as f32 * 2.0 - 1.0))
}

fn unit_of(v: [f32; 3]) -> [f32; 3] {
    let n = v.iter().map(|c| c * c).sum::<f32>().sqrt().max(1e-6);
    v.map(|c| c / n)
}
