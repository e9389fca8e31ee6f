//! The fused kernels against their tensor-op oracles, on flex, ndarray and wgpu: the hash
//! encoding's values (1e-5) and table gradients (1e-4) on layouts with hashed levels whose rows
//! many points share, points outside the box, more than 65 535 gathered rows and no points at
//! all; the packed composite's outputs and gradients on ragged rays (empty, one sample, up to
//! 70, densities past the optical-depth clamp); and the composite's backward against finite
//! differences (the hash encoding's, for both implementations, is in `ngp.rs`); the GPU
//! scatter-add in both of its modes and a launch past 65 535 workgroups; NeRF's positional
//! encoding against its tensor path on every backend and its backward against finite
//! differences; the fused dense layer (an MLP's, ReLU fused or not) against Burn's `Linear` on
//! every backend, and its backward against finite differences; the fused Adam step against
//! Burn's `Adam` on every backend, and its in-place writes only on tensors nothing else holds.

use burn::optim::{AdamConfig, AdamState, Optimizer};
use burn::prelude::*;
use nerf_core::config::Backend;
use nerf_core::encoding::{FrequencyEncodingConfig, HashEncodingConfig};
use nerf_core::field::{Activation, MlpConfig, OutputActivation};
use nerf_core::kernels::{
    AdamStep, AtomicAdd, DenseActivation, FrequencyLayout, Kernels, PackedLayout, adam_step, cube, dense, hash_encode,
    hash_encode_table_grad, packed_composite,
};
use nerf_core::render::render_packed;
use nerf_core::train::optimizer::FusedAdam;
use nerf_data::Rng;
use nerf_tests::{max_abs_diff, require_wgpu, tensor_values};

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
    // The CubeCL kernels: F = 2 and F = 3 are separate compilations (F is a kernel constant).
    assert_fused_equals_tensor(Backend::Wgpu, 2, 9000);
    assert_fused_equals_tensor(Backend::Wgpu, 3, 9000);
}

/// The table gradient of `grad` at `positions` on `device` with the scatter-add `mode`.
fn table_grad_on(device: &Device, features: usize, positions: &[f32], grad: &[f32], mode: AtomicAdd) -> Vec<f32> {
    let enc = config(Kernels::Fused).with_features(features).init(device);
    let n = positions.len() / 3;
    let p = Tensor::<2>::from_data(TensorData::new(positions.to_vec(), [n, 3]), device);
    let g = Tensor::<2>::from_data(TensorData::new(grad.to_vec(), [n, 4 * features]), device);
    tensor_values(hash_encode_table_grad(p, g, &enc.geometry(), mode))
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_cube_hash_encoding_backward_adds_alike_with_float_atomics_and_compare_and_swap() {
    require_wgpu("the_cube_hash_encoding_backward_adds_alike_with_float_atomics_and_compare_and_swap");
    // The scatter-add on the GPU backend against the CPU's deterministic one, in both of its
    // modes: compare-and-swap (forced) and the adapter's choice (float atomics where it has
    // them). Every tenth point repeats one before it, and the hashed levels collide, so units
    // race for the same rows; F = 2 and F = 3.
    let wgpu = nerf_cli::backend::device(Backend::Wgpu);
    let native = cube::float_atomic_add(&wgpu).expect("wgpu is a Cube device");
    eprintln!(
        "wgpu adapter: float atomic add {}",
        if native { "supported" } else { "not supported (compare-and-swap)" }
    );
    assert_eq!(cube::float_atomic_add(&Device::flex()), None);
    let n = 20_000;
    let p = points(n);
    for features in [2, 3] {
        let g: Vec<f32> = (0..n * 4 * features).map(|i| ((i * 7919) % 17) as f32 / 17.0 - 0.45).collect();
        let want = table_grad_on(&Device::flex(), features, &p, &g, AtomicAdd::Auto);
        let scale = want.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        assert!(scale > 1.0, "gradient {scale}");
        for mode in [AtomicAdd::CompareExchange, AtomicAdd::Auto] {
            let got = table_grad_on(&wgpu, features, &p, &g, mode);
            let d = max_abs_diff(&got, &want);
            eprintln!("F = {features}, {mode:?}: {d:e} of {scale}");
            assert!(d < 1e-4 * scale, "F = {features}, {mode:?}: differs by {d} (largest {scale})");
        }
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_cube_hash_encoding_covers_launches_past_65_535_workgroups() {
    require_wgpu("the_cube_hash_encoding_covers_launches_past_65_535_workgroups");
    // 1.1 M points × 16 levels = 17.6 M units: past 65 535 × 256, so the launch spreads its
    // workgroups over two grid dimensions; every unit must still find its own (point, level).
    // One feature per level keeps the output (70 MB) under wgpu's default 128 MiB buffer limit.
    let n = 1_100_000;
    let p = points(n);
    let features_of = |device: &Device| {
        let enc = config(Kernels::Fused).with_levels(16).with_features(1).init(device);
        let positions = Tensor::<2>::from_data(TensorData::new(p.clone(), [n, 3]), device);
        tensor_values(hash_encode(enc.table.val(), positions, &enc.geometry()))
    };
    let (want, got) = (features_of(&Device::flex()), features_of(&nerf_cli::backend::device(Backend::Wgpu)));
    assert_eq!(got.len(), n * 16);
    let d = max_abs_diff(&got, &want);
    assert!(d < 1e-5, "differs by {d}");
    // The last point's last level is the last unit: not left at the buffer's initial value.
    let (last, want_last) = (&got[got.len() - 16..], &want[want.len() - 16..]);
    assert!(last.iter().any(|v| *v != 0.0) && max_abs_diff(last, want_last) < 1e-5, "{last:?} against {want_last:?}");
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

/// `n` inputs `[n, 3]`: most in NeRF's scene box, every 17th far out (|x| up to 40, where the
/// tensor path's argument rounding passes 0.01 and the fused op takes its exact branch).
fn encoding_inputs(n: usize) -> Vec<f32> {
    let mut rng = Rng::new(21, 4);
    (0..n * 3)
        .map(|i| if (i / 3) % 17 == 16 { rng.uniform_in(-40.0, 40.0) } else { rng.uniform_in(-1.5, 1.5) } as f32)
        .collect()
}

/// The encoding of `x` and `∂L/∂x` of `L = Σ R ⊙ γ(x)` (R fixed, varied) on `device`.
fn frequency_probe(kernels: Kernels, layout: FrequencyLayout, device: &Device, x: &[f32]) -> (Vec<f32>, Vec<f32>) {
    let device = device.clone().autodiff();
    let n = x.len() / 3;
    let enc = FrequencyEncodingConfig::new(3, layout.octaves)
        .with_include_input(layout.include_input)
        .with_kernels(kernels)
        .init(&device);
    let input = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [n, 3]), &device).require_grad();
    let h = enc.forward(input.clone());
    let width = layout.width(3);
    let r: Vec<f32> = (0..n * width).map(|i| ((i * 104_729) % 11) as f32 / 11.0 - 0.45).collect();
    let grads = (h.clone() * Tensor::<2>::from_data(TensorData::new(r, [n, width]), &device)).sum().backward();
    (tensor_values(h), tensor_values(input.grad(&grads).expect("input gradient")))
}

fn assert_frequency_fused_equals_tensor(backend: Backend) {
    // NeRF's 10 octaves (and 4, the directions'), with and without the raw input, 5 000 points.
    let device = nerf_cli::backend::device(backend);
    let x = encoding_inputs(5000);
    for layout in
        [FrequencyLayout { octaves: 10, include_input: true }, FrequencyLayout { octaves: 4, include_input: false }]
    {
        let tensor = frequency_probe(Kernels::Tensor, layout, &device, &x);
        let fused = frequency_probe(Kernels::Fused, layout, &device, &x);
        assert_eq!(fused.0.len(), 5000 * layout.width(3));
        let scale = tensor.1.iter().fold(0.0f32, |m, v| m.max(v.abs()));
        let (d_out, d_grad) = (max_abs_diff(&fused.0, &tensor.0), max_abs_diff(&fused.1, &tensor.1));
        let bit_equal = fused.0.iter().zip(&tensor.0).filter(|(a, b)| a == b).count() as f64 / fused.0.len() as f64;
        eprintln!(
            "positional encoding, {backend:?}, {layout:?}: outputs differ by {d_out:e} ({:.1} % bit for bit), \
             input gradients by {d_grad:e} (largest {scale})",
            100.0 * bit_equal
        );
        assert!(d_out < 3e-7, "{backend:?} {layout:?}: outputs differ by {d_out}");
        assert!(d_grad < 1e-5 * scale, "{backend:?} {layout:?}: gradients differ by {d_grad} (largest {scale})");
        assert!(scale > 10.0, "gradient {scale}");
    }
}

#[test]
fn the_fused_positional_encoding_equals_the_tensor_path_on_the_cpu_backends() {
    for backend in [Backend::Flex, Backend::Ndarray] {
        assert_frequency_fused_equals_tensor(backend);
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_fused_positional_encoding_equals_the_tensor_path_on_wgpu() {
    require_wgpu("the_fused_positional_encoding_equals_the_tensor_path_on_wgpu");
    assert_frequency_fused_equals_tensor(Backend::Wgpu);
}

#[test]
fn the_fused_positional_encoding_backward_matches_finite_differences() {
    // L = Σ R ⊙ γ(x) + ½ Σ γ(x)² over 8 points, 5 octaves with the raw input: f64 central
    // differences of the f32 loss against the fused backward, every input.
    let layout = FrequencyLayout { octaves: 5, include_input: true };
    let x = encoding_inputs(8);
    let width = layout.width(3);
    let r: Vec<f32> = (0..8 * width).map(|i| ((i * 31) % 7) as f32 / 7.0 - 0.4).collect();
    let loss = |x: &[f32], device: &Device| {
        let enc = FrequencyEncodingConfig::new(3, 5).init(device);
        let input = Tensor::<2>::from_data(TensorData::new(x.to_vec(), [8, 3]), device);
        (input, enc)
    };
    let device = Device::flex().autodiff();
    let (input, enc) = loss(&x, &device);
    let input = input.require_grad();
    let h = enc.forward(input.clone());
    let rt = Tensor::<2>::from_data(TensorData::new(r.clone(), [8, width]), &device);
    let grads = ((h.clone() * rt).sum() + (h.clone() * h).sum() * 0.5).backward();
    let analytic = tensor_values(input.grad(&grads).expect("input gradient"));
    let value = |x: &[f32]| {
        let (input, enc) = loss(x, &Device::flex());
        let h = tensor_values(enc.forward(input));
        h.iter().zip(&r).map(|(h, r)| f64::from(*h) * f64::from(*r) + 0.5 * f64::from(*h) * f64::from(*h)).sum::<f64>()
    };
    for i in 0..x.len() {
        let step = 1e-3;
        let (mut plus, mut minus) = (x.clone(), x.clone());
        plus[i] += step;
        minus[i] -= step;
        let fd = (value(&plus) - value(&minus)) / (f64::from(plus[i]) - f64::from(minus[i]));
        let a = f64::from(analytic[i]);
        // A step of 1e-3 against the highest frequency 16π: a curvature error near
        // (16π)²·1e-6/6 of the derivative, so a relative bar of 1 %.
        assert!((fd - a).abs() < 1e-2 * (1.0 + a.abs()), "∂L/∂x[{i}] (x {}): analytic {a}, fd {fd}", x[i]);
    }
}

/// An MLP's outputs, its input's gradient and every weight's and bias's gradient for
/// `L = Σ R ⊙ mlp(x)` (R fixed, varied), for `kernels` on `device`: 5 000 rows (four full
/// blocks of the CPU's 1 024 and a partial one), 27 inputs, two hidden layers of 64 with
/// `hidden` between them and a sigmoid out.
fn dense_probe(kernels: Kernels, hidden: Activation, device: &Device) -> (Vec<f32>, Vec<f32>) {
    let device = device.clone().autodiff();
    let (n, input) = (5000, 27);
    let mlp = MlpConfig::new(input, 3)
        .with_width(64)
        .with_depth(2)
        .with_activation(hidden)
        .with_output_activation(OutputActivation::Sigmoid)
        .with_seed(3)
        .with_kernels(kernels)
        .init(&device);
    let mut rng = Rng::new(17, 2);
    let x: Vec<f32> = (0..n * input).map(|_| rng.uniform_in(-2.0, 2.0) as f32).collect();
    let x = Tensor::<2>::from_data(TensorData::new(x, [n, input]), &device).require_grad();
    let y = mlp.forward(x.clone());
    let r: Vec<f32> = (0..n * 3).map(|i| ((i * 7919) % 13) as f32 / 13.0 - 0.4).collect();
    let grads = (y.clone() * Tensor::<2>::from_data(TensorData::new(r, [n, 3]), &device)).sum().backward();
    let mut g = tensor_values(x.grad(&grads).expect("input gradient"));
    for layer in &mlp.layers {
        g.extend(tensor_values(layer.weight.val().grad(&grads).expect("weight gradient")));
        let bias = layer.bias.as_ref().expect("a bias");
        g.extend(tensor_values(bias.val().grad(&grads).expect("bias gradient")));
    }
    (tensor_values(y), g)
}

fn assert_dense_fused_equals_tensor(backend: Backend) {
    let device = nerf_cli::backend::device(backend);
    // ReLU (fused into the op) and softplus (the op without one, then Burn's softplus).
    for hidden in [Activation::Relu, Activation::Softplus] {
        let fused = dense_probe(Kernels::Fused, hidden, &device);
        assert_eq!(fused.0.len(), 5000 * 3);
        assert_agree(
            &format!("dense layers, {backend:?}, {hidden:?}"),
            dense_probe(Kernels::Tensor, hidden, &device),
            fused,
        );
    }
}

#[test]
fn the_fused_dense_layers_equal_the_tensor_path_on_the_cpu_backends() {
    for backend in [Backend::Flex, Backend::Ndarray] {
        assert_dense_fused_equals_tensor(backend);
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_fused_dense_layers_equal_the_tensor_path_on_wgpu() {
    require_wgpu("the_fused_dense_layers_equal_the_tensor_path_on_wgpu");
    assert_dense_fused_equals_tensor(Backend::Wgpu);
}

#[test]
fn the_fused_dense_backward_matches_finite_differences() {
    // y = relu(x·W + b) over 13 rows, 5 inputs, 4 outputs; L = Σ R ⊙ y + ½ Σ y²: f64 central
    // differences of the f32 loss against the op's backward, for every x, W and b.
    let (n, input, out) = (13, 5, 4);
    let mut rng = Rng::new(23, 5);
    let mut draw = |count: usize| -> Vec<f32> { (0..count).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect() };
    let (x, w, b) = (draw(n * input), draw(input * out), draw(out));
    let r: Vec<f32> = (0..n * out).map(|i| ((i * 31) % 7) as f32 / 7.0 - 0.4).collect();
    // The fixture keeps every pre-activation 0.005 from ReLU's kink: a step of 1e-3 in one value
    // (all within ±1) moves a pre-activation by at most 1e-3, so no difference crosses it.
    for row in 0..n {
        for j in 0..out {
            let z: f64 = f64::from(b[j])
                + (0..input).map(|k| f64::from(x[row * input + k]) * f64::from(w[k * out + j])).sum::<f64>();
            assert!(z.abs() > 0.005, "pre-activation {z} at ({row}, {j}) too near the kink: pick another seed");
        }
    }
    let tensors = |x: &[f32], w: &[f32], b: &[f32], device: &Device| {
        (
            Tensor::<2>::from_data(TensorData::new(x.to_vec(), [n, input]), device),
            Tensor::<2>::from_data(TensorData::new(w.to_vec(), [input, out]), device),
            Tensor::<1>::from_data(TensorData::new(b.to_vec(), [out]), device),
        )
    };
    let device = Device::flex().autodiff();
    let (xt, wt, bt) = tensors(&x, &w, &b, &device);
    let (xt, wt, bt) = (xt.require_grad(), wt.require_grad(), bt.require_grad());
    let y = dense(xt.clone(), wt.clone(), bt.clone(), DenseActivation::Relu);
    let rt = Tensor::<2>::from_data(TensorData::new(r.clone(), [n, out]), &device);
    let grads = ((y.clone() * rt).sum() + (y.clone() * y).sum() * 0.5).backward();
    let analytic = [xt, wt].map(|t| tensor_values(t.grad(&grads).expect("gradient")));
    let analytic = [analytic[0].clone(), analytic[1].clone(), tensor_values(bt.grad(&grads).expect("bias gradient"))];
    let value = |p: &[Vec<f32>; 3]| {
        let (x, w, b) = tensors(&p[0], &p[1], &p[2], &Device::flex());
        let y = tensor_values(dense(x, w, b, DenseActivation::Relu));
        y.iter().zip(&r).map(|(y, r)| f64::from(*y) * f64::from(*r) + 0.5 * f64::from(*y) * f64::from(*y)).sum::<f64>()
    };
    let params = [x, w, b];
    let mut zero_grads = 0;
    for (which, name) in ["x", "W", "b"].iter().enumerate() {
        for i in 0..params[which].len() {
            let step = 1e-3;
            let (mut plus, mut minus) = (params.clone(), params.clone());
            plus[which][i] += step;
            minus[which][i] -= step;
            let fd = (value(&plus) - value(&minus)) / (f64::from(plus[which][i]) - f64::from(minus[which][i]));
            let a = f64::from(analytic[which][i]);
            zero_grads += usize::from(a == 0.0);
            assert!((fd - a).abs() < 1e-2 * (1.0 + a.abs()), "∂L/∂{name}[{i}]: analytic {a}, fd {fd}");
        }
    }
    // Not every gradient vanishes (the ReLU leaves some units on).
    assert!(zero_grads < (n * input + input * out + out) / 2, "{zero_grads} zero gradients");
}

/// `steps` Adam steps of one parameter `[rows, 7]` with seeded gradients, by `optim` (the fused
/// op or Burn's `Adam`): the parameter and both moments after each step, concatenated.
fn adam_trace<O>(optim: &O, device: &Device, rows: usize, steps: usize) -> Vec<f32>
where
    O: Optimizer<State<2> = AdamState<2>>,
{
    let mut rng = Rng::new(31, 7);
    let mut draw = |scale: f64| -> Tensor<2> {
        let values: Vec<f32> = (0..rows * 7).map(|_| rng.uniform_in(-scale, scale) as f32).collect();
        Tensor::from_data(TensorData::new(values, [rows, 7]), device)
    };
    let mut param = draw(1.0);
    let mut state = None;
    let mut trace = Vec::new();
    for step in 0..steps {
        // Gradients of changing size, a few exactly zero (Adam's `0/(0 + ε)`).
        let grad = draw(10f64.powi(step as i32 - 2)).mask_fill(draw(1.0).greater_elem(0.9), 0.0);
        let (p, s) = optim.step(0.01, param, grad, state);
        let s = s.expect("Adam keeps a state");
        trace.extend(tensor_values(p.clone()));
        trace.extend(tensor_values(s.momentum.moment_1.clone()));
        trace.extend(tensor_values(s.momentum.moment_2.clone()));
        (param, state) = (p, Some(s));
    }
    trace
}

fn assert_adam_fused_equals_burn(backend: Backend) {
    let device = nerf_cli::backend::device(backend);
    // instant-ngp's β₂ and ε; 10 000 rows: 70 000 values, three of the host pass's tasks.
    let fused = FusedAdam { beta_1: 0.9, beta_2: 0.99, epsilon: 1e-15, lazy: false };
    let burn = AdamConfig::new().with_beta_2(0.99).with_epsilon(1e-15).build();
    for rows in [1, 10_000] {
        let (a, b) = (adam_trace(&burn, &device, rows, 6), adam_trace(&fused, &device, rows, 6));
        assert_eq!(a.len(), rows * 7 * 3 * 6);
        // The same f32 operations in the same order: equal to rounding (flex's composed ops
        // and the fused loop may contract differently), relative to the values' size.
        let worst = a.iter().zip(&b).map(|(x, y)| (x - y).abs() / x.abs().max(1e-3)).fold(0.0f32, f32::max);
        assert!(worst <= 1e-6, "{backend:?}, {rows} rows: fused Adam is {worst} from Burn's (relative)");
    }
}

/// The lazy step (`kernels/adam.rs`) against its two oracles on `backend`: where no gradient
/// value is 0 it is the dense step bit for bit, over several steps; where rows are untouched
/// (gradient 0) in some steps, each value follows Adam's recurrences in f64 applied only at
/// the steps that touched it, with the global step count in the bias corrections, and an
/// untouched value keeps its parameter and moments exactly.
fn assert_lazy_adam(backend: Backend) {
    let device = nerf_cli::backend::device(backend);
    let (b1, b2, eps, lr) = (0.9f32, 0.99f32, 1e-15f32, 0.01f32);
    let dense = FusedAdam { beta_1: b1, beta_2: b2, epsilon: eps, lazy: false };
    let lazy = FusedAdam { lazy: true, ..dense };
    let (rows, width, steps) = (3000, 4, 5);
    let mut rng = Rng::new(5, 11);
    let param0: Vec<f32> = (0..rows * width).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect();
    // Every value non-zero (|g| ≥ 0.1): the same steps.
    let full: Vec<Vec<f32>> = (0..steps)
        .map(|_| {
            (0..rows * width)
                .map(|_| (rng.uniform_in(0.1, 1.0) * if rng.uniform() < 0.5 { -1.0 } else { 1.0 }) as f32)
                .collect()
        })
        .collect();
    // Row r is untouched at step t when (r + t) % 3 == 0: its gradient row is exactly 0.
    let sparse: Vec<Vec<f32>> = full
        .iter()
        .enumerate()
        .map(|(t, g)| g.iter().enumerate().map(|(i, v)| if (i / width + t) % 3 == 0 { 0.0 } else { *v }).collect())
        .collect();
    let run = |optim: &FusedAdam, grads: &[Vec<f32>]| -> Vec<Vec<f32>> {
        let tensor = |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [rows, width]), &device);
        let (mut param, mut state) = (tensor(&param0), None);
        let mut out = Vec::new();
        for g in grads {
            let (p, s): (Tensor<2>, Option<AdamState<2>>) = optim.step(f64::from(lr), param, tensor(g), state);
            let s = s.expect("state");
            out.push(tensor_values(p.clone()));
            out.push(tensor_values(s.momentum.moment_1.clone()));
            out.push(tensor_values(s.momentum.moment_2.clone()));
            (param, state) = (p, Some(s));
        }
        out
    };
    assert_eq!(run(&lazy, &full), run(&dense, &full), "{backend:?}: lazy ≠ dense with every row touched");
    let got = run(&lazy, &sparse);
    let (mut p, mut m, mut v): (Vec<f64>, Vec<f64>, Vec<f64>) =
        (param0.iter().map(|x| f64::from(*x)).collect(), vec![0.0; rows * width], vec![0.0; rows * width]);
    let mut untouched_checked = 0;
    for (t, g) in sparse.iter().enumerate() {
        let time = t as i32 + 1;
        let (c1, c2) = (1.0 - f64::from(b1).powi(time), 1.0 - f64::from(b2).powi(time));
        for i in 0..rows * width {
            let gi = f64::from(g[i]);
            if gi == 0.0 {
                // Exactly the previous step's values (or the start's).
                let before = |k: usize| if t == 0 { [param0[i], 0.0, 0.0][k] } else { got[3 * (t - 1) + k][i] };
                assert_eq!([got[3 * t][i], got[3 * t + 1][i], got[3 * t + 2][i]], [before(0), before(1), before(2)]);
                untouched_checked += 1;
                continue;
            }
            m[i] = f64::from(b1) * m[i] + (1.0 - f64::from(b1)) * gi;
            v[i] = f64::from(b2) * v[i] + (1.0 - f64::from(b2)) * gi * gi;
            p[i] -= f64::from(lr) * (m[i] / c1) / ((v[i] / c2).sqrt() + f64::from(eps));
        }
        let worst = (0..rows * width).map(|i| (f64::from(got[3 * t][i]) - p[i]).abs()).fold(0.0, f64::max);
        assert!(worst < 1e-5, "{backend:?}, step {}: the lazy step is {worst} from its f64 oracle", t + 1);
    }
    assert!(untouched_checked > rows * width * steps / 4, "{untouched_checked} untouched values checked");
}

#[test]
fn the_lazy_adam_step_is_dense_where_touched_and_leaves_untouched_rows_on_the_cpu_backends() {
    for backend in [Backend::Flex, Backend::Ndarray] {
        assert_lazy_adam(backend);
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_lazy_adam_step_is_dense_where_touched_and_leaves_untouched_rows_on_wgpu() {
    require_wgpu("the_lazy_adam_step_is_dense_where_touched_and_leaves_untouched_rows_on_wgpu");
    assert_lazy_adam(Backend::Wgpu);
}

#[test]
fn the_fused_adam_step_equals_burns_adam_on_the_cpu_backends() {
    for backend in [Backend::Flex, Backend::Ndarray] {
        assert_adam_fused_equals_burn(backend);
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_fused_adam_step_equals_burns_adam_on_wgpu() {
    require_wgpu("the_fused_adam_step_equals_burns_adam_on_wgpu");
    assert_adam_fused_equals_burn(Backend::Wgpu);
}

/// On flex the op writes the parameter and the moments in place, which it may only do when
/// nothing else holds them: a clone taken before the step keeps its values, and the step's
/// results are the closed-form first step.
#[test]
fn the_fused_adam_step_overwrites_only_unshared_tensors() {
    let device = Device::flex();
    let values: Vec<f32> = (0..1000).map(|i| i as f32 / 1000.0).collect();
    let tensor = || Tensor::<1>::from_data(TensorData::new(values.clone(), [1000]), &device);
    let step = AdamStep { lr: 0.1, beta_1: 0.9, beta_2: 0.99, epsilon: 1e-15, time: 1, lazy: false };
    let param = tensor();
    let held = param.clone();
    let (moved, m, v) = adam_step(param, tensor(), tensor().zeros_like(), tensor().zeros_like(), step);
    assert_eq!(tensor_values(held), values, "a clone of the parameter was overwritten");
    // From zero moments each value moves by lr (g/|g|), except the zero gradient at index 0.
    let moved = tensor_values(moved);
    assert_eq!(moved[0], 0.0);
    assert!(moved.iter().zip(&values).skip(1).all(|(p, x)| (x - p - 0.1).abs() < 1e-6), "θ − lr·sign(g)");
    assert!(max_abs_diff(&tensor_values(m), &values.iter().map(|g| 0.1 * g).collect::<Vec<_>>()) < 1e-7);
    assert!(tensor_values(v).iter().zip(&values).all(|(v, g)| (v - 0.01 * g * g).abs() < 1e-7));
}
