//! The fused kernels against their tensor-op oracles: the hash encoding's values (1e-5) and
//! table gradients (1e-4) on flex, ndarray and wgpu, on layouts with hashed levels whose rows
//! many points share, points outside the box, more than 65 535 gathered rows and no points at
//! all; and the fused backward against finite differences.

use burn::module::Param;
use burn::prelude::*;
use nerf_core::config::Backend;
use nerf_core::encoding::{HashEncoding, HashEncodingConfig};
use nerf_core::kernels::{Kernels, hash_encode};
use nerf_data::Rng;
use nerf_tests::{require_wgpu, tensor_values};

/// Four levels, the finest three hashed into 2^10 rows (collisions), init scale large enough
/// that features are not all near zero.
fn config(kernels: Kernels) -> HashEncodingConfig {
    HashEncodingConfig::new()
        .with_levels(4)
        .with_features(2)
        .with_base_resolution(6)
        .with_finest_resolution(96)
        .with_log2_table(10)
        .with_init_scale(0.5)
        .with_aabb_min([-1.0, -0.5, -2.0])
        .with_aabb_max([1.0, 1.5, 0.5])
        .with_seed(5)
        .with_kernels(kernels)
}

/// `n` points: random in a box a little larger than the encoding's (some clamp), every tenth
/// repeated exactly, the rest spread.
fn points(n: usize) -> Vec<f32> {
    let mut rng = Rng::new(9, 1);
    let mut p: Vec<f32> = Vec::with_capacity(n * 3);
    for i in 0..n {
        if i % 10 == 9 {
            let j = (i / 10) * 3;
            p.extend_from_slice(&[p[j], p[j + 1], p[j + 2]]);
        } else {
            p.extend(
                [rng.uniform_in(-1.2, 1.2), rng.uniform_in(-0.7, 1.7), rng.uniform_in(-2.2, 0.7)].map(|v| v as f32),
            );
        }
    }
    p
}

/// Features and the table gradient of `L = Σ h ⊙ R` (R fixed, varied), for `kernels` and
/// `features` per level on `device`.
fn probe(kernels: Kernels, features: usize, device: &Device, n: usize) -> (Vec<f32>, Vec<f32>) {
    let device = device.clone().autodiff();
    let enc = config(kernels).with_features(features).init(&device);
    let width = 4 * features;
    let h = enc.forward(&points(n)); // [n, 4·F]
    let weights: Vec<f32> = (0..n * width).map(|i| ((i * 7919) % 13) as f32 / 13.0 - 0.4).collect();
    let r = Tensor::<2>::from_data(TensorData::new(weights, [n, width]), &device);
    let grads = (h.clone() * r).sum().backward();
    let grad = enc.table.val().grad(&grads).expect("table gradient");
    (tensor_values(h), tensor_values(grad))
}

fn max_abs_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

fn assert_fused_equals_tensor(backend: Backend, features: usize, n: usize) {
    let device = nerf_cli::backend::device(backend);
    let (h_tensor, g_tensor) = probe(Kernels::Tensor, features, &device, n);
    let (h_fused, g_fused) = probe(Kernels::Fused, features, &device, n);
    assert_eq!(h_fused.len(), n * 4 * features);
    let scale = g_tensor.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let (dh, dg) = (max_abs_diff(&h_fused, &h_tensor), max_abs_diff(&g_fused, &g_tensor));
    eprintln!(
        "{backend:?}, F = {features}: {n} points, features differ by {dh:e}, gradients by {dg:e} (largest {scale})"
    );
    assert!(dh < 1e-5, "{backend:?}: features differ by {dh}");
    assert!(dg < 1e-4 * scale.max(1.0), "{backend:?}: table gradients differ by {dg} (largest {scale})");
    // The gradient is not trivially zero, and rows are shared: some take many contributions.
    assert!(scale > 1.0, "{backend:?}: gradient {scale}");
}

#[test]
fn the_fused_hash_encoding_equals_the_tensor_path_on_the_cpu_backends() {
    // 9 000 points × 4 levels × 8 corners = 288 000 gathered rows (past 65 535), into a table
    // of 343 + 3 × 1 024 rows; F = 2 (the default: fixed-size loops) and F = 3 (the general ones).
    for backend in [Backend::Flex, Backend::Ndarray] {
        assert_fused_equals_tensor(backend, 2, 9000);
        assert_fused_equals_tensor(backend, 3, 9000);
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_fused_hash_encoding_equals_the_tensor_path_on_wgpu() {
    require_wgpu("the_fused_hash_encoding_equals_the_tensor_path_on_wgpu");
    assert_fused_equals_tensor(Backend::Wgpu, 2, 9000);
}

#[test]
fn the_fused_hash_encoding_of_no_points_is_empty_and_one_point_is_exact() {
    let device = Device::flex().autodiff();
    let enc = config(Kernels::Fused).init(&device);
    let geometry = enc.geometry();
    let none = hash_encode(enc.table.val(), Tensor::<2>::zeros([0, 3], &device), &geometry);
    assert_eq!(none.dims(), [0, 8]);
    let grads = none.sum().backward();
    let g = tensor_values(enc.table.val().grad(&grads).expect("a (zero) table gradient"));
    assert!(g.iter().all(|v| *v == 0.0));
    assert_eq!(enc.forward(&[]).dims(), [0, 8]);
    // One point: each level's feature is the weighted sum of its corner rows, by hand.
    let p = [0.3f32, 0.2, -0.9];
    let got = tensor_values(enc.forward(&p));
    let table = tensor_values(enc.table.val());
    let u = geometry.normalise(p);
    for level in 0..4 {
        let (rows, w) = geometry.corners(level, u);
        for f in 0..2 {
            let want: f32 = (0..8).map(|c| w[c] * table[rows[c] * 2 + f]).sum();
            assert!((got[level * 2 + f] - want).abs() < 1e-6, "level {level} feature {f}");
        }
    }
}

fn set_table(enc: &mut HashEncoding, values: Vec<f32>, device: &Device) {
    let rows = values.len() / 2;
    enc.table = Param::from_tensor(Tensor::from_data(TensorData::new(values, [rows, 2]), device));
}

#[test]
fn the_fused_backward_matches_finite_differences() {
    // L = Σ_p Σ_c sin(3·h_c(p) + c) over 64 points, through the fused op, on flex.
    // A coarsest level of 2 cells a side (27 rows), so that rows are shared by many corners.
    let device = Device::flex().autodiff();
    let config = config(Kernels::Fused).with_base_resolution(2);
    let enc = config.init(&device);
    let pts = points(64);
    let loss_of = |enc: &HashEncoding| -> Tensor<1> {
        let h = enc.forward(&pts); // [64, 8]
        let offsets = Tensor::<2>::from_data(
            TensorData::new((0..8).map(|c| c as f32).collect::<Vec<f32>>(), [1, 8]),
            &enc.table.device(),
        );
        (h * 3.0 + offsets).sin().sum()
    };
    let grads = loss_of(&enc).backward();
    let analytic = tensor_values(enc.table.val().grad(&grads).expect("table gradient"));
    let base = tensor_values(enc.table.val().inner());
    // The rows the points use most (shared by many corners) and a few unused ones.
    let lookup = enc.lookup(&pts);
    let mut counts = vec![0usize; base.len() / 2];
    lookup.rows.iter().for_each(|r| counts[*r as usize] += 1);
    let mut order: Vec<usize> = (0..counts.len()).collect();
    order.sort_by_key(|r| std::cmp::Reverse(counts[*r]));
    let mut checked = order[..12].to_vec();
    checked.extend(order.iter().rev().take(3));
    assert!(counts[order[0]] > 8, "the check must include rows shared by many corners");
    let inner = Device::flex();
    let eps = 1e-2f32;
    for &row in &checked {
        for f in 0..2 {
            let value = |delta: f32| {
                let mut v = base.clone();
                v[row * 2 + f] += delta;
                let mut e = config.init(&inner);
                set_table(&mut e, v, &inner);
                f64::from(loss_of(&e).into_scalar::<f32>())
            };
            let fd = (value(eps) - value(-eps)) / (2.0 * f64::from(eps));
            let a = f64::from(analytic[row * 2 + f]);
            assert!(
                (fd - a).abs() < 2e-3 * (1.0 + a.abs()),
                "row {row} (used {}×) feature {f}: analytic {a}, fd {fd}",
                counts[row]
            );
        }
    }
}
