//! The device ray marcher (`kernels/ray_march.rs`: a count pass, a fill pass, early
//! termination's counts) against the host marcher it mirrors (`models/ngp/ray_marcher.rs`),
//! on flex, ndarray and wgpu (its CubeCL kernels): the same samples, in the same places, on
//! rays that miss the box, run parallel to a face (inside and outside its slab), are clipped
//! by near and far inside the box, have unnormalised directions, a jittered first step, and
//! reach `max_samples`; the batch budget cutting the same rays; early termination keeping the
//! same samples. Then the ngp model with either marcher: the same render and gradients, and on
//! flex the same fit of the procedural scene, bit for bit.

use burn::prelude::*;
use nerf_core::config::{Backend, load_config};
use nerf_core::kernels::{
    MarchGrid, ray_march_count, ray_march_fill, ray_transmittance_count, rays_tensor, starts_within_budget,
};
use nerf_core::models::ForwardOptions;
use nerf_core::models::nerfw::Appearance;
use nerf_core::models::ngp::{MarchOptions, NgpModelConfig, OccupancyGrid, PackedSamples, march, transmittance_mask};
use nerf_core::train::{SceneEvent, SceneFit, fit_scene};
use nerf_data::{Aabb, RayBatchCpu, Rng};
use nerf_tests::{max_abs_diff, repo_root, require_wgpu, tensor_values};

/// A 32³ grid over a box that is not a cube: about 80 % of the cells occupied at random in
/// half of its 4³ blocks of 8³ cells (a checkerboard), the others empty, so that the host
/// walk skips empty blocks (`models/ngp/empty_blocks.rs`) where the CubeCL kernel tests every
/// step.
fn grid() -> OccupancyGrid {
    let aabb = Aabb { min: [-1.0, -0.5, -1.5], max: [1.5, 1.0, 0.5] };
    let mut grid = OccupancyGrid::new(32, aabb, 0.5, 0.9);
    let mut rng = Rng::new(21, 2);
    grid.set_occupied(|c| {
        let (i, j, k) = (c % 32 / 8, c / 32 % 32 / 8, c / 1024 / 8);
        rng.uniform() < 0.8 && (i + j + k) % 2 == 0
    });
    assert!(grid.blocks().occupied_blocks() == 32, "half the blocks are empty");
    grid
}

/// `n` rays of every kind the marcher meets (see the module doc).
fn rays(n: usize) -> RayBatchCpu {
    let mut rng = Rng::new(7, 3);
    let mut u = |lo: f64, hi: f64| rng.uniform_in(lo, hi) as f32;
    let mut rays = RayBatchCpu::default();
    for i in 0..n {
        let mut o = [u(-3.0, 3.0), u(-3.0, 3.0), u(-3.0, 3.0)];
        let aim = [u(-1.0, 1.5), u(-0.5, 1.0), u(-1.5, 0.5)];
        let scale = u(0.5, 2.0);
        let mut d: [f32; 3] = std::array::from_fn(|a| (aim[a] - o[a]) * scale);
        if i % 7 == 3 {
            // Parallel to the y slab [-0.5, 1]: inside it (every other one) or outside it.
            d[1] = 0.0;
            o[1] = if i % 14 == 3 { 0.2 } else { 1.7 };
        } else if i % 11 == 5 {
            // Above the box and pointing away from it: a miss.
            o[2] = 4.0;
            d[2] = 1.0;
        }
        rays.origins.extend_from_slice(&o);
        rays.directions.extend_from_slice(&d);
        // Every fifth ray starts and ends part of the way in (t is in units of |d|).
        let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let (near, far) = if i % 5 == 0 { (u(2.0, 3.0) / len, u(3.2, 4.5) / len) } else { (0.0, 100.0) };
        rays.near.push(near);
        rays.far.push(far);
        rays.colors.extend_from_slice(&[0.5; 3]);
        rays.background.extend_from_slice(&[1.0; 3]);
        rays.image.push(0);
    }
    rays
}

/// The jitters the host marcher draws from `Rng::new(seed, 0)`, one per ray in order.
fn jitters(n: usize, seed: u64) -> Vec<f32> {
    nerf_core::models::ngp::peek_jitters(n, Some(&Rng::new(seed, 0)))
}

const STEP: f32 = 0.02;
const MAX_SAMPLES: usize = 60;

fn options(sample_budget: usize) -> MarchOptions {
    MarchOptions { step: STEP, max_samples: MAX_SAMPLES, sample_budget, contraction: None, cone_angle: 0.0 }
}

/// The device marcher on `device`: counts, the starts within `budget`, the samples.
fn device_march(
    rays: &RayBatchCpu,
    jitter: &[f32],
    grid: &OccupancyGrid,
    budget: usize,
    device: &Device,
) -> (Vec<usize>, PackedSamples) {
    let g = MarchGrid::new(grid, STEP, MAX_SAMPLES);
    let t = rays_tensor(&rays.origins, &rays.directions, &rays.near, &rays.far, jitter, device);
    let counts = ray_march_count(t.clone(), &g);
    let starts = starts_within_budget(&counts, budget);
    let s = ray_march_fill(t, &g, starts.clone());
    let td = tensor_values(s.t_delta);
    let out = PackedSamples {
        ray_start: starts,
        positions: tensor_values(s.positions),
        t: td.iter().step_by(2).copied().collect(),
        delta: td.iter().skip(1).step_by(2).copied().collect(),
        ray: tensor_values(s.ray).iter().map(|r| *r as usize).collect(),
        ..Default::default()
    };
    (counts, out)
}

/// The device marcher equals the host marcher on `backend`: the same rays, the same samples,
/// positions, `t` and `δ` within `tolerance` (0: bit for bit).
fn assert_marchers_agree(backend: Backend, tolerance: f32) {
    let device = nerf_cli::backend::device(backend);
    let grid = grid();
    let n = 3000;
    let rays = rays(n);
    for (seed, jittered) in [(0, false), (4, true)] {
        let jitter = if jittered { jitters(n, seed) } else { vec![0.0; n] };
        let mut rng = Rng::new(seed, 0);
        let host = march(&rays, &grid.aabb, Some(&grid), options(0), jittered.then_some(&mut rng));
        let (counts, dev) = device_march(&rays, &jitter, &grid, 0, &device);
        // The oracle's own spread: misses, parallel rays, clipped rays and capped ones occur.
        let per_ray: Vec<usize> = host.ray_start.windows(2).map(|w| w[1] - w[0]).collect();
        let empty = per_ray.iter().filter(|c| **c == 0).count();
        let capped = per_ray.iter().filter(|c| **c == MAX_SAMPLES).count();
        eprintln!(
            "{backend:?}, jitter {jittered}: {} samples, {empty} empty rays, {capped} at max_samples",
            host.len()
        );
        assert!(empty > n / 20 && capped > n / 50 && host.len() > 20 * n, "the rays exercise every case");
        assert_eq!(counts, per_ray, "{backend:?}: count pass");
        assert_eq!(dev.ray_start, host.ray_start, "{backend:?}: starts");
        assert_eq!(dev.ray, host.ray, "{backend:?}: ray of each sample");
        for (what, a, b) in
            [("positions", &dev.positions, &host.positions), ("t", &dev.t, &host.t), ("δ", &dev.delta, &host.delta)]
        {
            let d = max_abs_diff(a, b);
            assert!(d <= tolerance, "{backend:?}, jitter {jittered}: {what} differ by {d}");
        }
    }
    // The batch budget cuts after the same ray as the host's.
    let jitter = jitters(n, 9);
    let mut rng = Rng::new(9, 0);
    let budget = 10_000;
    let host = march(&rays, &grid.aabb, Some(&grid), options(budget), Some(&mut rng));
    let (_, dev) = device_march(&rays, &jitter, &grid, budget, &device);
    assert!(host.rays() < n && host.len() >= budget, "the budget cuts the batch");
    assert_eq!(dev.ray_start, host.ray_start, "{backend:?}: budgeted starts");
    assert!(max_abs_diff(&dev.positions, &host.positions) <= tolerance);
}

#[test]
fn the_device_marcher_keeps_the_host_marchers_samples_on_the_cpu_backends() {
    // The CPU implementations are the host marcher's own walk: bit for bit.
    assert_marchers_agree(Backend::Flex, 0.0);
    assert_marchers_agree(Backend::Ndarray, 0.0);
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_device_marcher_keeps_the_host_marchers_samples_on_wgpu() {
    require_wgpu("the_device_marcher_keeps_the_host_marchers_samples_on_wgpu");
    // The CubeCL kernels follow the host's arithmetic step for step.
    assert_marchers_agree(Backend::Wgpu, 1e-6);
}

/// Early termination's counts on `backend` against `transmittance_mask`'s: densities from 0
/// to past the optical-depth clamp, so rays end early, late and never.
fn assert_termination_agrees(backend: Backend) {
    let device = nerf_cli::backend::device(backend);
    let grid = grid();
    let n = 2000;
    let rays = rays(n);
    let host = march(&rays, &grid.aabb, Some(&grid), options(0), None);
    let mut rng = Rng::new(3, 8);
    let sigma: Vec<f32> = (0..host.len())
        .map(|i| if i % 97 == 0 { 5e4 } else { (rng.uniform() * rng.uniform() * 40.0) as f32 })
        .collect();
    for epsilon in [1e-4, 0.3, 0.0] {
        let keep = transmittance_mask(&host, &sigma, epsilon);
        let want: Vec<usize> =
            host.ray_start.windows(2).map(|w| keep[w[0]..w[1]].iter().filter(|k| **k).count()).collect();
        // What is kept is a prefix of each ray.
        for (r, w) in host.ray_start.windows(2).enumerate() {
            assert!(keep[w[0]..w[0] + want[r]].iter().all(|k| *k), "ray {r} keeps a prefix");
        }
        let t_delta: Vec<f32> = host.t.iter().zip(&host.delta).flat_map(|(t, d)| [*t, *d]).collect();
        let s = Tensor::<1>::from_data(TensorData::new(sigma.clone(), [host.len()]), &device);
        let td = Tensor::<2>::from_data(TensorData::new(t_delta, [host.len(), 2]), &device);
        let got = ray_transmittance_count(s, td, &host.ray_start, epsilon);
        assert_eq!(got, want, "{backend:?}: ε = {epsilon}");
        let dropped = host.len() - want.iter().sum::<usize>();
        eprintln!("{backend:?}: ε = {epsilon} drops {dropped} of {} samples", host.len());
        assert_eq!(dropped == 0, epsilon == 0.0, "ε = {epsilon}: {dropped} dropped");
    }
}

#[test]
fn early_termination_counts_agree_with_the_host_mask_on_the_cpu_backends() {
    assert_termination_agrees(Backend::Flex);
    assert_termination_agrees(Backend::Ndarray);
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn early_termination_counts_agree_with_the_host_mask_on_wgpu() {
    require_wgpu("early_termination_counts_agree_with_the_host_mask_on_wgpu");
    assert_termination_agrees(Backend::Wgpu);
}

/// The quickstart-ngp model with `marcher` on `backend`, after a few occupancy updates (so the
/// grid culls), on a training batch (jittered, early termination on): colours, the table
/// gradient, and the sample counts.
fn model_probe(backend: Backend, marcher: &str) -> (Vec<f32>, Vec<f32>, usize, usize) {
    model_probe_with(backend, marcher, &[], Appearance::Mean)
}

/// [`model_probe`] with `extra` settings and `appearance`, on the rays of training image 1.
fn model_probe_with(
    backend: Backend,
    marcher: &str,
    extra: &[&str],
    appearance: Appearance,
) -> (Vec<f32>, Vec<f32>, usize, usize) {
    let mut sets = vec![format!("model.ngp.marcher=\"{marcher}\""), "model.ngp.early_stop=0.3".to_string()];
    sets.extend(extra.iter().map(|s| s.to_string()));
    let config = load_config(&repo_root().join("configs/quickstart-ngp.toml"), &sets).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train");
    let device = nerf_cli::backend::device(backend).autodiff();
    let mut model = NgpModelConfig::from_run(&config, &train).init(&device);
    let on_device = marcher == "device" || (marcher == "auto" && backend == Backend::Wgpu);
    assert_eq!(model.marches_on_device(), on_device, "{backend:?}, marcher {marcher}");
    let mut rng = Rng::new(5, 5);
    for _ in 0..3 {
        model.update_occupancy(&mut rng, 1, 0.5);
    }
    let rays = train.image_rays(1, 300, 400);
    let options = ForwardOptions { sample_budget: 0, early_stop: true, appearance, train_poses: false };
    let out = model.forward(&rays, &options, Some(&mut Rng::new(6, 0)));
    let target = Tensor::<2>::from_data(TensorData::new(rays.colors.clone(), [rays.len(), 3]), &device);
    let grads = (out.render.rgb.clone() - target).powf_scalar(2.0).mean().backward();
    let table =
        model.field.position_encoding.hash().expect("a hash grid").table.val().grad(&grads).expect("table gradient");
    (tensor_values(out.render.rgb), tensor_values(table), out.marched, out.samples)
}

/// Both marchers' probes: colours within `rgb`, gradients within `grad` of the largest.
fn assert_models_agree(
    what: &str,
    a: (Vec<f32>, Vec<f32>, usize, usize),
    b: (Vec<f32>, Vec<f32>, usize, usize),
    rgb: f32,
    grad: f32,
) {
    let scale = a.1.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    let (d_rgb, d_grad) = (max_abs_diff(&a.0, &b.0), max_abs_diff(&a.1, &b.1));
    eprintln!("{what}: {} → {} samples; rgb differ by {d_rgb:e}, gradients by {d_grad:e} (largest {scale})", a.2, a.3);
    assert_eq!((a.2, a.3), (b.2, b.3), "{what}: marched and kept samples");
    assert!(a.3 < a.2, "{what}: early termination drops samples");
    assert!(scale > 0.0, "{what}: the table gets a gradient");
    assert!(d_rgb <= rgb, "{what}: rgb differ by {d_rgb}");
    assert!(d_grad <= grad * scale, "{what}: table gradients differ by {d_grad}");
}

#[test]
fn the_ngp_model_renders_and_trains_alike_with_either_marcher_on_the_cpu_backends() {
    let host = model_probe(Backend::Flex, "host");
    assert_models_agree("flex, device vs host", model_probe(Backend::Flex, "device"), host.clone(), 0.0, 0.0);
    assert_models_agree("ndarray device vs flex host", model_probe(Backend::Ndarray, "device"), host, 1e-5, 1e-4);
    // NeRF-A: each sample reads its ray's image latent (image 1 here), with either marcher.
    let a = ["model.nerfw.appearance_dim=4"];
    let host = model_probe_with(Backend::Flex, "host", &a, Appearance::PerImage);
    let device = model_probe_with(Backend::Flex, "device", &a, Appearance::PerImage);
    let mean = model_probe_with(Backend::Flex, "device", &a, Appearance::Mean);
    assert!(max_abs_diff(&mean.0, &host.0) > 1e-4, "the image's latent changes the colours");
    assert_models_agree("flex NeRF-A, device vs host", device, host, 0.0, 0.0);
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_ngp_model_renders_and_trains_alike_with_either_marcher_on_wgpu() {
    require_wgpu("the_ngp_model_renders_and_trains_alike_with_either_marcher_on_wgpu");
    // `auto` marches on the device on wgpu; the oracle is the host marcher on flex.
    let host = model_probe(Backend::Flex, "host");
    assert_models_agree("wgpu auto vs flex host", model_probe(Backend::Wgpu, "auto"), host.clone(), 1e-5, 1e-4);
    assert_models_agree("wgpu host vs flex host", model_probe(Backend::Wgpu, "host"), host, 1e-5, 1e-4);
}

/// A 150-step fit of the quickstart-ngp preset on flex with `marcher`.
fn fit(marcher: &str) -> SceneFit {
    let sets = ["train.steps=150".to_string(), "eval.every=0".to_string(), format!("model.ngp.marcher=\"{marcher}\"")];
    let config = load_config(&repo_root().join("configs/quickstart-ngp.toml"), &sets).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train");
    let val = nerf_data::load_split(&config.data, nerf_data::Split::Val).expect("val");
    fit_scene(&config, &train, Some(&val), &Device::flex(), None, &mut |_: SceneEvent<'_>| {
        std::ops::ControlFlow::Continue(())
    })
    .expect("fit")
}

#[test]
fn a_fit_with_the_device_marcher_on_flex_is_the_host_marchers_fit() {
    // On the CPU backends the device marcher is the host marcher's walk, and it takes the
    // host's jitters from the run's generator (one per ray marched): the two fits are the
    // same fit, to the last bit.
    let (host, device) = (fit("host"), fit("device"));
    eprintln!("150 steps: host marcher {:.4} dB, device marcher {:.4} dB", host.final_psnr, device.final_psnr);
    assert!(host.final_psnr > 18.0, "the host fit learns: {:.2}", host.final_psnr);
    assert_eq!(host.final_psnr.to_bits(), device.final_psnr.to_bits(), "{} vs {}", host.final_psnr, device.final_psnr);
    assert_eq!(host.samples_per_ray.to_bits(), device.samples_per_ray.to_bits());
}
