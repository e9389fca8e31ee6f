//! The fused kernels against their tensor-op oracles, on flex, ndarray and wgpu: the hash
//! encoding's values (1e-5) and table gradients (1e-4) on layouts with hashed levels whose rows
//! many points share, points outside the box, more than 65 535 gathered rows and no points at
//! all; the packed composite's outputs and gradients on ragged rays (empty, one sample, up to
//! 70, densities past the optical-depth clamp); and the composite's backward against finite
//! differences (the hash encoding's, for both implementations, is in `ngp.rs`).

use burn::prelude::*;
use nerf_core::config::Backend;
use nerf_core::encoding::HashEncodingConfig;
use nerf_core::kernels::{Kernels, PackedLayout, hash_encode, packed_composite};
use nerf_core::render::render_packed;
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

/// Fused `(outputs, gradients)` against the tensor path's: outputs within 1e-5, gradients
/// within 1e-4 of the largest, which must not vanish.
fn assert_agree(what: &str, tensor: (Vec<f32>, Vec<f32>), fused: (Vec<f32>, Vec<f32>)) {
    let scale = tensor.1.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let (d_out, d_grad) = (max_abs_diff(&fused.0, &tensor.0), max_abs_diff(&fused.1, &tensor.1));
    eprintln!("{what}: outputs differ by {d_out:e}, gradients by {d_grad:e} (largest {scale})");
    assert!(d_out < 1e-5, "{what}: outputs differ by {d_out}");
    assert!(d_grad < 1e-4 * scale.max(1.0), "{what}: gradients differ by {d_grad} (largest {scale})");
    assert!(scale > 0.1, "{what}: gradient {scale}");
}

fn assert_fused_equals_tensor(backend: Backend, features: usize, n: usize) {
    let device = nerf_cli::backend::device(backend);
    let fused = probe(Kernels::Fused, features, &device, n);
    assert_eq!(fused.0.len(), n * 4 * features);
    assert_agree(
        &format!("hash encoding, {backend:?}, F = {features}, {n} points"),
        probe(Kernels::Tensor, features, &device, n),
        fused,
    );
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

/// A random packed layout: `rays` rays of 0 to `max` samples (every 7th empty, every 11th
/// one sample), σ positive with some past the optical-depth clamp, t ascending per ray.
fn packed_layout(rays: usize, max: usize, seed: u64) -> (PackedLayout, Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut rng = Rng::new(seed, 2);
    let (mut ray_start, mut t, mut delta, mut sigma, mut rgb) = (vec![0usize], vec![], vec![], vec![], vec![]);
    for r in 0..rays {
        let n = if r % 7 == 0 {
            0
        } else if r % 11 == 0 {
            1
        } else {
            1 + (rng.uniform_in(0.0, max as f64) as usize).min(max - 1)
        };
        let mut at = rng.uniform_in(0.5, 2.0) as f32;
        for _ in 0..n {
            let d = rng.uniform_in(0.005, 0.08) as f32;
            t.push(at + 0.5 * d);
            delta.push(d);
            at += d;
            // Mostly moderate densities; one in 50 so dense its σδ passes the clamp (100).
            sigma.push(if rng.uniform_in(0.0, 1.0) < 0.02 { 5e3 } else { rng.uniform_in(0.01, 30.0) as f32 });
            rgb.extend(
                [rng.uniform_in(0.0, 1.0), rng.uniform_in(0.0, 1.0), rng.uniform_in(0.0, 1.0)].map(|v| v as f32),
            );
        }
        ray_start.push(t.len());
    }
    let background: Vec<f32> = (0..rays * 3).map(|_| rng.uniform_in(0.0, 1.0) as f32).collect();
    (PackedLayout { ray_start, t, delta }, sigma, rgb, background)
}

/// Outputs `[rgb (R·3), depth (R), opacity (R)]` and the gradients of σ and the colours for
/// `L = Σ rgb ⊙ A + Σ depth·b + Σ opacity·c` (fixed varied A, b, c), fused or tensor.
fn composite_probe(fused: bool, device: &Device, rays: usize, max: usize) -> (Vec<f32>, Vec<f32>, usize) {
    let device = device.clone().autodiff();
    let (layout, sigma, rgb, background) = packed_layout(rays, max, 3);
    let s = layout.samples();
    let sig = Tensor::<1>::from_data(TensorData::new(sigma, [s]), &device).require_grad();
    let col = Tensor::<2>::from_data(TensorData::new(rgb, [s, 3]), &device).require_grad();
    let bg = Tensor::<2>::from_data(TensorData::new(background, [rays, 3]), &device);
    let (c, d, o) = if fused {
        let r = packed_composite(sig.clone(), col.clone(), bg, &layout);
        (r.rgb, r.depth, r.opacity)
    } else {
        let r = render_packed(sig.clone(), col.clone(), &layout.ray_start, &layout.t, &layout.delta, bg);
        (r.rgb, r.depth, r.opacity)
    };
    let vary =
        |n: usize, k: usize| -> Vec<f32> { (0..n).map(|i| (((i + k) * 7919) % 17) as f32 / 17.0 - 0.3).collect() };
    let a = Tensor::<2>::from_data(TensorData::new(vary(rays * 3, 0), [rays, 3]), &device);
    let b = Tensor::<1>::from_data(TensorData::new(vary(rays, 5), [rays]), &device);
    let w = Tensor::<1>::from_data(TensorData::new(vary(rays, 11), [rays]), &device);
    let grads = ((c.clone() * a).sum() + (d.clone() * b).sum() + (o.clone() * w).sum()).backward();
    let mut out = tensor_values(c);
    out.extend(tensor_values(d));
    out.extend(tensor_values(o));
    let mut g = tensor_values(sig.grad(&grads).expect("dσ"));
    g.extend(tensor_values(col.grad(&grads).expect("dc")));
    (out, g, layout.samples())
}

fn assert_composite_fused_equals_tensor(backend: Backend, rays: usize, max: usize) {
    let device = nerf_cli::backend::device(backend);
    let (out, grad, samples) = composite_probe(false, &device, rays, max);
    let (fused_out, fused_grad, _) = composite_probe(true, &device, rays, max);
    let what = format!("packed composite, {backend:?}, {rays} rays, {samples} samples");
    assert_agree(&what, (out, grad), (fused_out, fused_grad));
}

#[test]
fn the_fused_packed_composite_equals_the_tensor_path_on_the_cpu_backends() {
    // 2 000 rays of up to 70 samples (55 000 packed samples, 140 000 padded slots),
    // empty and one-sample rays among them.
    for backend in [Backend::Flex, Backend::Ndarray] {
        assert_composite_fused_equals_tensor(backend, 2000, 70);
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_fused_packed_composite_equals_the_tensor_path_on_wgpu() {
    require_wgpu("the_fused_packed_composite_equals_the_tensor_path_on_wgpu");
    assert_composite_fused_equals_tensor(Backend::Wgpu, 600, 40);
}

#[test]
fn the_fused_composite_backward_matches_finite_differences() {
    // L = Σ sin(3·rgb) + Σ depth² + 2·Σ opacity over 6 rays, in f64 finite differences of
    // every σ and every colour of the first 40 samples.
    let device = Device::flex().autodiff();
    let (layout, sigma, rgb, background) = packed_layout(6, 12, 8);
    let s = layout.samples();
    let loss = |sigma: &[f32], rgb: &[f32], device: &Device| -> Tensor<1> {
        let sig = Tensor::<1>::from_data(TensorData::new(sigma.to_vec(), [s]), device);
        let col = Tensor::<2>::from_data(TensorData::new(rgb.to_vec(), [s, 3]), device);
        let bg = Tensor::<2>::from_data(TensorData::new(background.clone(), [6, 3]), device);
        let r = packed_composite(sig, col, bg, &layout);
        (r.rgb * 3.0).sin().sum() + (r.depth.clone() * r.depth).sum() + r.opacity.sum() * 2.0
    };
    let sig = Tensor::<1>::from_data(TensorData::new(sigma.clone(), [s]), &device).require_grad();
    let col = Tensor::<2>::from_data(TensorData::new(rgb.clone(), [s, 3]), &device).require_grad();
    let bg = Tensor::<2>::from_data(TensorData::new(background.clone(), [6, 3]), &device);
    let r = packed_composite(sig.clone(), col.clone(), bg, &layout);
    let l = (r.rgb * 3.0).sin().sum() + (r.depth.clone() * r.depth).sum() + r.opacity.sum() * 2.0;
    let grads = l.backward();
    let (ds, dc) = (tensor_values(sig.grad(&grads).expect("dσ")), tensor_values(col.grad(&grads).expect("dc")));
    let inner = Device::flex();
    let value = |sigma: &[f32], rgb: &[f32]| f64::from(loss(sigma, rgb, &inner).into_scalar::<f32>());
    let mut checked = 0;
    for i in 0..s.min(40) {
        // σ: a relative step (densities span 0.01 to 30; the clamped ones have no gradient).
        let h = (1e-2 * sigma[i]).max(1e-3);
        let (mut plus, mut minus) = (sigma.clone(), sigma.clone());
        plus[i] += h;
        minus[i] -= h;
        let fd = (value(&plus, &rgb) - value(&minus, &rgb)) / (2.0 * f64::from(h));
        let a = f64::from(ds[i]);
        assert!((fd - a).abs() < 5e-3 * (1.0 + a.abs()), "dσ[{i}] (σ {}): analytic {a}, fd {fd}", sigma[i]);
        for k in 0..3 {
            let (mut plus, mut minus) = (rgb.clone(), rgb.clone());
            plus[i * 3 + k] += 1e-2;
            minus[i * 3 + k] -= 1e-2;
            let fd = (value(&sigma, &plus) - value(&sigma, &minus)) / 2e-2;
            let a = f64::from(dc[i * 3 + k]);
            assert!((fd - a).abs() < 5e-3 * (1.0 + a.abs()), "dc[{i}][{k}]: analytic {a}, fd {fd}");
        }
        checked += 1;
    }
    assert!(checked >= 20, "only {checked} samples checked");
}
