//! The instant-ngp path: the hash encoding against closed forms and finite differences, the
//! packed (compacted) renderer against a direct CPU composite on every backend, and the whole
//! ngp model on the procedural scene against a measured PSNR bar.

use burn::module::Param;
use burn::prelude::*;
use nerf_core::config::{Backend, load_config};
use nerf_core::encoding::{HashEncoding, HashEncodingConfig};
use nerf_core::kernels::Kernels;
use nerf_core::render::render_packed;
use nerf_core::train::{SceneEvent, SceneFit, fit_scene};
use nerf_data::Rng;
use nerf_tests::{max_abs_diff, repo_root, require_wgpu, tensor_values};

fn set_table(enc: &mut HashEncoding, values: Vec<f32>, features: usize, device: &Device) {
    let rows = values.len() / features;
    enc.table = Param::from_tensor(Tensor::from_data(TensorData::new(values, [rows, features]), device));
}

/// A trilinear polynomial of the unit-cube coordinate, which trilinear interpolation reproduces
/// exactly.
fn trilinear(u: [f32; 3], f: usize) -> f32 {
    let k = f as f32 + 1.0;
    0.3 * k + 1.1 * u[0] - 0.7 * k * u[1] + 0.4 * u[2] + 0.9 * u[0] * u[1] - 0.5 * k * u[1] * u[2]
        + 0.25 * u[0] * u[1] * u[2]
}

#[test]
fn a_dense_level_is_exact_trilinear_interpolation() {
    let device = Device::flex();
    // 6 cells per axis, 7³ = 343 vertices ≤ 2^10 rows: one dense level over [-2, 1]³.
    let config = HashEncodingConfig::new()
        .with_levels(1)
        .with_features(2)
        .with_base_resolution(6)
        .with_finest_resolution(6)
        .with_log2_table(10)
        .with_aabb_min([-2.0; 3])
        .with_aabb_max([1.0; 3]);
    let mut enc = config.init(&device);
    let level = enc.level_layout()[0];
    assert!(level.dense && level.rows == 343);
    let n = 7;
    let mut table = vec![0f32; 343 * 2];
    for k in 0..n {
        for j in 0..n {
            for i in 0..n {
                let row = i + n * (j + n * k);
                assert_eq!(enc.vertex_row(0, [i as u32, j as u32, k as u32]), row, "dense index");
                for f in 0..2 {
                    table[row * 2 + f] = trilinear([i as f32 / 6.0, j as f32 / 6.0, k as f32 / 6.0], f);
                }
            }
        }
    }
    set_table(&mut enc, table, 2, &device);
    let mut rng = Rng::new(9, 9);
    let mut points: Vec<f32> = (0..3 * 200).map(|_| rng.uniform_in(-2.0, 1.0) as f32).collect();
    points.extend_from_slice(&[-2.0, -2.0, -2.0, 1.0, 1.0, 1.0, -0.5, 0.0, 1.0]); // corners and a face
    let got = tensor_values(enc.forward(&points));
    for (p, v) in points.chunks_exact(3).zip(got.chunks_exact(2)) {
        let u = [0, 1, 2].map(|a| (p[a] + 2.0) / 3.0);
        for f in 0..2 {
            assert!((v[f] - trilinear(u, f)).abs() < 1e-5, "at {p:?} feature {f}: {} vs {}", v[f], trilinear(u, f));
        }
    }
}

#[test]
fn encoding_gradients_match_finite_differences() {
    // Both implementations: the tensor-op path and the fused kernel (its own backward).
    for kernels in [Kernels::Tensor, Kernels::Fused] {
        encoding_gradients_match_finite_differences_with(kernels);
    }
}

fn encoding_gradients_match_finite_differences_with(kernels: Kernels) {
    // Three levels, the finest two hashed into 2^9 rows (collisions included), and a nonlinear
    // loss L = Σ_p Σ_c sin(3·h_c(p) + c) over the encodings h of a fixed set of points.
    let device = Device::flex().autodiff();
    let config = HashEncodingConfig::new()
        .with_kernels(kernels)
        .with_levels(3)
        .with_features(2)
        .with_base_resolution(4)
        .with_finest_resolution(32)
        .with_log2_table(9)
        .with_init_scale(0.5)
        .with_seed(3);
    let enc = config.init(&device);
    assert!(enc.level_layout()[0].dense && !enc.level_layout()[2].dense);
    let mut rng = Rng::new(4, 4);
    let points: Vec<f32> = (0..3 * 64).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect();
    let lookup = enc.lookup(&points);
    let loss_of = |enc: &HashEncoding| -> Tensor<1> {
        let h = enc.forward(&points); // [64, 6]
        let offsets = Tensor::<2>::from_data(
            TensorData::new((0..6).map(|c| c as f32).collect::<Vec<f32>>(), [1, 6]),
            &enc.table.device(),
        );
        (h * 3.0 + offsets).sin().sum()
    };
    let grads = loss_of(&enc).backward();
    let analytic = tensor_values(enc.table.val().grad(&grads).expect("table gradient"));
    let base = tensor_values(enc.table.val().inner());
    let rows = base.len() / 2;
    // Rows the points touch most (collisions sum several contributions), and some untouched.
    let mut counts = vec![0usize; rows];
    lookup.rows.iter().for_each(|r| counts[*r as usize] += 1);
    let mut order: Vec<usize> = (0..rows).collect();
    order.sort_by_key(|r| std::cmp::Reverse(counts[*r]));
    let mut checked = order[..12].to_vec();
    checked.extend(order.iter().rev().take(3));
    let inner = Device::flex();
    let eps = 1e-2f32;
    for &row in &checked {
        for f in 0..2 {
            let mut plus = base.clone();
            let mut minus = base.clone();
            plus[row * 2 + f] += eps;
            minus[row * 2 + f] -= eps;
            let value = |v: Vec<f32>| {
                let mut e = config.init(&inner);
                set_table(&mut e, v, 2, &inner);
                f64::from(loss_of(&e).into_scalar::<f32>())
            };
            let fd = (value(plus) - value(minus)) / (2.0 * f64::from(eps));
            let a = f64::from(analytic[row * 2 + f]);
            assert!(
                (fd - a).abs() < 2e-3 * (1.0 + a.abs()),
                "{kernels}: row {row} (used {}×) feature {f}: analytic {a}, fd {fd}",
                counts[row]
            );
        }
    }
    assert!(counts[order[0]] > 8, "the check must include rows shared by many corners");
}

/// Ragged rays: 3, 0, 1 and 5 samples.
const RAY_START: [usize; 5] = [0, 3, 3, 4, 9];

fn packed_inputs() -> (Vec<f32>, Vec<f32>, Vec<f32>, Vec<f32>) {
    let mut rng = Rng::new(21, 1);
    let sigma: Vec<f32> = (0..9).map(|_| rng.uniform_in(0.0, 3.0) as f32).collect();
    let rgb: Vec<f32> = (0..27).map(|_| rng.uniform() as f32).collect();
    let t: Vec<f32> = (0..9).map(|i| 1.0 + 0.1 * i as f32).collect();
    let delta: Vec<f32> = (0..9).map(|_| rng.uniform_in(0.05, 0.4) as f32).collect();
    (sigma, rgb, t, delta)
}

/// The direct composite on the CPU: `Σ Tᵢαᵢcᵢ + T_end·background`.
fn composite_cpu(sigma: &[f32], rgb: &[f32], delta: &[f32], background: [f32; 3]) -> Vec<f32> {
    let mut out = Vec::new();
    for r in 0..4 {
        let (mut transmittance, mut c) = (1.0f64, [0.0f64; 3]);
        for i in RAY_START[r]..RAY_START[r + 1] {
            let alpha = 1.0 - (-(f64::from(sigma[i]) * f64::from(delta[i]))).exp();
            for k in 0..3 {
                c[k] += transmittance * alpha * f64::from(rgb[i * 3 + k]);
            }
            transmittance *= 1.0 - alpha;
        }
        out.extend((0..3).map(|k| (c[k] + transmittance * f64::from(background[k])) as f32));
    }
    out
}

/// Packed render on `backend`: colours, and gradients of Σ colour·weights w.r.t. σ and rgb.
fn packed_probe(backend: Backend) -> (Vec<f32>, Vec<f32>, Vec<f32>) {
    let device = nerf_cli::backend::device(backend).autodiff();
    let (sigma, rgb, t, delta) = packed_inputs();
    let s = Tensor::<1>::from_data(TensorData::new(sigma, [9]), &device).require_grad();
    let c = Tensor::<2>::from_data(TensorData::new(rgb, [9, 3]), &device).require_grad();
    let bg = Tensor::<2>::from_data(TensorData::new([0.2f32, 0.5, 0.9].repeat(4), [4, 3]), &device);
    let out = render_packed(s.clone(), c.clone(), &RAY_START, &t, &delta, bg);
    let w = Tensor::<2>::from_data(
        TensorData::new((0..12).map(|i| 0.5 + 0.1 * i as f32).collect::<Vec<f32>>(), [4, 3]),
        &device,
    );
    let loss = (out.rgb.clone() * w).sum();
    let grads = loss.backward();
    (
        tensor_values(out.rgb),
        tensor_values(s.grad(&grads).expect("σ gradient")),
        tensor_values(c.grad(&grads).expect("rgb gradient")),
    )
}

#[test]
fn packed_rendering_is_the_direct_composite_and_agrees_across_cpu_backends() {
    let (sigma, rgb, _, delta) = packed_inputs();
    let want = composite_cpu(&sigma, &rgb, &delta, [0.2, 0.5, 0.9]);
    let flex = packed_probe(Backend::Flex);
    assert!(max_abs_diff(&flex.0, &want) < 1e-6, "{:?} vs {want:?}", flex.0);
    assert_eq!(&flex.0[3..6], &[0.2, 0.5, 0.9], "a ray without samples shows the background");
    // d(Σ w·rgb)/d rgb_i = w_r · Tᵢαᵢ: positive exactly for real samples.
    assert!(flex.2.iter().all(|g| *g > 0.0));
    // Finite differences of the CPU composite for the σ gradient.
    let weights: Vec<f64> = (0..12).map(|i| 0.5 + 0.1 * i as f64).collect();
    let objective = |s: &[f32]| -> f64 {
        composite_cpu(s, &rgb, &delta, [0.2, 0.5, 0.9]).iter().zip(&weights).map(|(c, w)| f64::from(*c) * w).sum()
    };
    for i in 0..9 {
        let (mut p, mut m) = (sigma.clone(), sigma.clone());
        p[i] += 1e-3;
        m[i] -= 1e-3;
        let fd = (objective(&p) - objective(&m)) / 2e-3;
        assert!((fd - f64::from(flex.1[i])).abs() < 1e-3, "σ {i}: fd {fd} vs {}", flex.1[i]);
    }
    let nd = packed_probe(Backend::Ndarray);
    for (what, a, b) in [("rgb", &nd.0, &flex.0), ("dσ", &nd.1, &flex.1), ("drgb", &nd.2, &flex.2)] {
        assert!(max_abs_diff(a, b) < 1e-5, "ndarray vs flex {what}");
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn packed_rendering_agrees_on_wgpu() {
    require_wgpu("packed_rendering_agrees_on_wgpu");
    let (nd, gpu) = (packed_probe(Backend::Ndarray), packed_probe(Backend::Wgpu));
    for (what, a, b) in [("rgb", &nd.0, &gpu.0), ("dσ", &nd.1, &gpu.1), ("drgb", &nd.2, &gpu.2)] {
        assert!(max_abs_diff(a, b) < 1e-5, "ndarray vs wgpu {what}");
    }
}

/// A 150-step fit of `configs/quickstart-ngp.toml` with `sets` on flex, validated at the end.
fn fit_quickstart_ngp(sets: &[&str]) -> SceneFit {
    fit_preset("configs/quickstart-ngp.toml", &[&["train.steps=150"], sets].concat())
}

/// A fit of the preset `preset` (relative to the repository) with `sets` on flex, validated
/// at the end only.
fn fit_preset(preset: &str, sets: &[&str]) -> SceneFit {
    let sets: Vec<String> = ["eval.every=0"].iter().chain(sets).map(|s| s.to_string()).collect();
    let config = load_config(&repo_root().join(preset), &sets).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train");
    let val = nerf_data::load_split(&config.data, nerf_data::Split::Val).expect("val");
    fit_scene(&config, &train, Some(&val), &Device::flex(), None, &mut |_: SceneEvent<'_>| {
        std::ops::ControlFlow::Continue(())
    })
    .expect("fit")
}

/// Distance from `p` to the union of the procedural scene's spheres (negative inside).
fn sphere_union_distance(p: [f32; 3]) -> f32 {
    nerf_data::ProceduralScene::default()
        .spheres
        .iter()
        .map(|s| (0..3).map(|k| (p[k] - s.centre[k]).powi(2)).sum::<f32>().sqrt() - s.radius)
        .fold(f32::INFINITY, f32::min)
}

#[test]
fn the_ngp_model_fits_the_procedural_scene() {
    let fit = fit_quickstart_ngp(&[]);
    let ngp = fit.state.model.ngp().expect("an NGP model");
    let usage = ngp.usage();
    // The spheres fill a small part of the box: the grid must have found the empty space.
    assert!(usage.occupied_cells * 2 < usage.grid_cells, "{usage:?}");
    assert!(fit.samples_per_ray < 40.0, "{} samples per ray", fit.samples_per_ray);
    // Measured (seed 0, 2-core machine): 150 steps reach 21.96 dB on 2 val views at 6.0
    // samples per ray, with 562 of 4096 cells occupied. The bar leaves 2 dB.
    eprintln!("ngp model: val PSNR {:.2} dB, {:.1} samples per ray, {usage:?}", fit.final_psnr, fit.samples_per_ray);
    assert!(fit.final_psnr > 20.0, "val PSNR {}", fit.final_psnr);
    // The same fit with the tensor-op hash encoding (the fused kernel's oracle) lands within
    // 0.3 dB: the two differ only in float summation order. Measured: 21.96 dB with either.
    assert_eq!(ngp.field.position_encoding.kernels(), Kernels::Fused);
    let tensor = fit_quickstart_ngp(&["model.kernels=\"tensor\""]);
    eprintln!("ngp model, tensor kernels: val PSNR {:.2} dB", tensor.final_psnr);
    assert!(
        (fit.final_psnr - tensor.final_psnr).abs() < 0.3,
        "fused {} vs tensor {}",
        fit.final_psnr,
        tensor.final_psnr
    );
}

#[test]
fn the_ngp_field_holds_any_spatial_encoding_and_the_hash_grid_beats_frequencies() {
    // The same sampler, occupancy grid and MLPs with NeRF's γ (10 octaves of the
    // box-normalised position) in place of the hash grid: the lecture's ablation.
    let hash = fit_quickstart_ngp(&[]);
    let freq = fit_quickstart_ngp(&["model.ngp.encoding=\"frequency\""]);
    let model = freq.state.model.ngp().expect("an NGP model");
    let encoding = &model.field.position_encoding;
    assert!(encoding.hash().is_none());
    assert_eq!(encoding.output_dim(), 3 + 2 * 10 * 3);
    assert_eq!(burn::module::Module::num_params(encoding), 0, "γ has no parameters");
    assert!(model.usage().table_rows.is_empty(), "no table to report");
    let constant = freq.baseline_psnr.expect("a val split");
    eprintln!(
        "ngp field: hash {:.2} dB, frequency {:.2} dB, constant image {constant:.2} dB ({} and {} parameters)",
        hash.final_psnr, freq.final_psnr, hash.params, freq.params
    );
    // Measured (seed 0, 150 steps, flex): hash 21.96 dB with 238 979 parameters, frequency
    // 21.01 dB with 11 603 (the MLPs alone), the constant image 10.95 dB. The scene's spheres
    // are smooth: γ gets close; the grid still leads. The bars leave half of each margin.
    assert!(freq.final_psnr > constant + 5.0, "frequency {} vs constant {constant}", freq.final_psnr);
    assert!(hash.final_psnr > freq.final_psnr + 0.45, "hash {} vs frequency {}", hash.final_psnr, freq.final_psnr);
}

#[test]
fn the_contracted_ngp_model_fits_the_procedural_scene_beyond_its_box() {
    // The box doubled: its inner half is the scene's ±1 box, the world beyond it the shell.
    let fit = fit_quickstart_ngp(&["model.ngp.aabb=[-2, -2, -2, 2, 2, 2]", "model.ngp.contraction=\"mipnerf360\""]);
    let ngp = fit.state.model.ngp().expect("an NGP model");
    assert!(ngp.contraction().is_some());
    // A world point inside the inner box is its own field position; one far away is inside the box.
    assert_eq!(ngp.field_position([0.25, -0.5, 0.75]), [0.25, -0.5, 0.75]);
    assert!(ngp.field_position([1e4, 0.0, 0.0])[0] < 2.0);
    eprintln!("contracted ngp: val PSNR {:.2} dB, {:.1} samples per ray", fit.final_psnr, fit.samples_per_ray);
    // Measured (seed 0): 17.48 dB on 2 val views at 12.2 samples per ray, and 17.51 dB with the
    // same ±2 box and no contraction (the box's inner half has half the cells: the bounded test
    // above reaches 21.96 on ±1). A constant image scores 10.95. The bar leaves 2 dB.
    assert!(fit.final_psnr > 15.5, "val PSNR {}", fit.final_psnr);
}

#[test]
fn exports_of_a_contracted_model_read_its_field_at_contracted_world_points() {
    use nerf_core::export::{FieldProbe, MeshOptions, ModelProbe, mesh_box, mesh_field};
    let fit = fit_quickstart_ngp(&["model.ngp.aabb=[-2, -2, -2, 2, 2, 2]", "model.ngp.contraction=\"mipnerf360\""]);
    let ngp = fit.state.model.ngp().expect("an NGP model");
    let probe = ModelProbe::new(&fit.state.model, &Device::flex(), 4096).expect("a probe");
    // World points inside the inner box, in the shell and far beyond it: the probe's density
    // is the field's at each point's contracted position, 0 where the grid is empty there.
    let world: Vec<[f32; 3]> = (0..64)
        .map(|i| {
            let r = [0.2, 0.9, 1.5, 3.0, 8.0, 40.0, 1e3, 1e5][i % 8];
            let (a, b) = (i as f32 * 0.7, i as f32 * 1.3);
            [r * a.cos() * b.cos(), r * a.sin() * b.cos(), r * b.sin()]
        })
        .collect();
    let flat: Vec<f32> = world.iter().flatten().copied().collect();
    let field: Vec<f32> = world.iter().flat_map(|&p| ngp.field_position(p)).collect();
    let sigma = ngp.density_at_field(&field);
    let got = probe.density(&flat);
    let mut occupied = 0;
    for (i, p) in world.iter().enumerate() {
        let want = if ngp.grid.is_occupied(ngp.field_position(*p)) { sigma[i] } else { 0.0 };
        occupied += usize::from(want != 0.0);
        assert!((got[i] - want).abs() <= 1e-4 * want.abs().max(1.0), "{p:?}: {} vs {want}", got[i]);
    }
    assert!(occupied > 0, "every probe point fell in empty cells");
    // The mesh is taken over the world box the grid spans (±2): its largest piece is the
    // spheres, not the shell beyond them.
    let config = load_config(&repo_root().join("configs/quickstart-ngp.toml"), &[]).expect("preset").config;
    let val = nerf_data::load_split(&config.data, nerf_data::Split::Val).expect("val");
    let b = mesh_box(&fit.state.model, &val);
    assert_eq!((b.min, b.max), ([-2.0; 3], [2.0; 3]));
    let options = MeshOptions { resolution: 48, smooth: 0, largest: 1, colors: false };
    let (mesh, report) = mesh_field(&probe, b, 10.0, &options).expect("a surface");
    let distances: Vec<f32> = mesh.vertices.iter().map(|&v| sphere_union_distance(v).abs()).collect();
    let near = distances.iter().filter(|d| **d < 0.15).count() as f64 / distances.len() as f64;
    eprintln!(
        "contracted export: {} vertices, {:.1} % within 0.15 of the spheres, {report:?}",
        mesh.vertices.len(),
        100.0 * near
    );
    assert!(mesh.vertices.iter().all(|v| v.iter().all(|c| c.abs() <= 2.0)));
    // Measured (seed 0): 1 116 vertices, 65.2 % of them within 0.15 of the spheres.
    assert!(near > 0.5, "{:.1} % of the mesh lies on the spheres", 100.0 * near);
}

#[test]
fn on_an_unbounded_scene_the_contraction_models_the_sky_that_a_box_smears() {
    // quickstart-sky as it is (400 steps): the spheres under a textured sky 25 units out. A
    // ±2 box (cameras inside it) can only paint the sky at the wrong depth; the contraction
    // puts it where it is.
    let contracted = fit_preset("configs/quickstart-sky.toml", &["eval.val_images=8"]);
    let boxed = fit_preset(
        "configs/quickstart-sky.toml",
        &["eval.val_images=8", "model.ngp.contraction=\"none\"", "model.ngp.aabb=[-2, -2, -2, 2, 2, 2]"],
    );
    let constant = contracted.baseline_psnr.expect("a val split");
    eprintln!(
        "under the sky: contracted {:.2} dB, box {:.2} dB, constant image {constant:.2} dB",
        contracted.final_psnr, boxed.final_psnr
    );
    // Measured (seed 0): contracted over ±6 27.71 dB on the 8 val views (over ±2, the preset
    // before docs/results/captures.md, 24.43), the ±2 box 14.97 dB (its training PSNR is 27:
    // it fits the training views with sky painted at the wrong depth), the best constant
    // image 16.28 dB; configs/sweeps/sky_ngp.toml has 8 seeds of each.
    assert!(contracted.final_psnr > constant + 4.0, "contracted {} vs constant {constant}", contracted.final_psnr);
    assert!(
        contracted.final_psnr > boxed.final_psnr + 5.0,
        "contracted {} vs box {}",
        contracted.final_psnr,
        boxed.final_psnr
    );
}

/// The NGP model's forward colours and table gradient for fixed rays on `backend`.
fn ngp_probe(backend: Backend) -> (Vec<f32>, Vec<f32>) {
    let config = load_config(&repo_root().join("configs/quickstart-ngp.toml"), &[]).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train");
    let shape = nerf_core::models::ngp::NgpModelConfig::from_run(&config, &train);
    let device = nerf_cli::backend::device(backend).autodiff();
    let model = shape.init(&device);
    let rays = train.image_rays(0, 300, 200);
    let out = model.forward(&rays, &nerf_core::models::ForwardOptions::default(), None);
    let target = Tensor::<2>::from_data(TensorData::new(rays.colors.clone(), [rays.len(), 3]), &device);
    let loss = (out.render.rgb.clone() - target).powf_scalar(2.0).mean();
    let grads = loss.backward();
    (
        tensor_values(out.render.rgb),
        tensor_values(
            model
                .field
                .position_encoding
                .hash()
                .expect("a hash grid")
                .table
                .val()
                .grad(&grads)
                .expect("table gradient"),
        ),
    )
}

fn select_gradient(backend: Backend, picks: usize) -> Vec<f32> {
    let device = nerf_cli::backend::device(backend).autodiff();
    let rows = 5000;
    let table = Tensor::<2>::zeros([rows, 2], &device).require_grad();
    let idx: Vec<i32> = (0..picks).map(|i| ((i * 7919) % rows) as i32).collect();
    let weights = Tensor::<2>::from_data(
        TensorData::new((0..picks * 2).map(|i| (i % 5) as f32).collect::<Vec<f32>>(), [picks, 2]),
        &device,
    );
    let grads = (nerf_core::ops::select_rows(table.clone(), &idx) * weights).sum().backward();
    tensor_values(table.grad(&grads).expect("gradient"))
}

/// Picks of 5000 rows, 2 features: more than three chunks of `select`.
const PICKS: usize = 200_000;

/// The gradient of `Σ wᵢ·t[idxᵢ]` with respect to row r: the sum of the wᵢ that picked r.
fn select_oracle() -> Vec<f32> {
    let mut want = vec![0f32; 5000 * 2];
    for i in 0..PICKS {
        for f in 0..2 {
            want[((i * 7919) % 5000) * 2 + f] += ((i * 2 + f) % 5) as f32;
        }
    }
    want
}

#[test]
fn chunked_select_gradients_count_every_pick_on_the_cpu_backends() {
    const { assert!(PICKS > 3 * nerf_core::ops::SELECT_CHUNK) };
    let want = select_oracle();
    for backend in [Backend::Flex, Backend::Ndarray] {
        assert!(max_abs_diff(&select_gradient(backend, PICKS), &want) < 1e-3, "{backend:?}");
    }
}

/// Burn's wgpu backward of `select` applied only the first 65 535 picks before the chunking.
#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn chunked_select_gradients_count_every_pick_on_wgpu() {
    require_wgpu("chunked_select_gradients_count_every_pick_on_wgpu");
    assert!(max_abs_diff(&select_gradient(Backend::Wgpu, PICKS), &select_oracle()) < 1e-3, "wgpu");
}

#[test]
fn the_ngp_model_agrees_across_the_cpu_backends() {
    // Same CPU-drawn weights, same CPU-computed samples and hash rows: the backends differ only
    // in float reduction order.
    let (rgb_f, g_f) = ngp_probe(Backend::Flex);
    let (rgb_n, g_n) = ngp_probe(Backend::Ndarray);
    let scale = g_n.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    assert!(scale > 0.0, "the table gets a gradient");
    assert!(max_abs_diff(&rgb_f, &rgb_n) < 1e-5, "rgb ndarray vs flex");
    assert!(max_abs_diff(&g_f, &g_n) < 1e-4 * scale, "table gradient ndarray vs flex");
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_ngp_model_agrees_on_wgpu() {
    require_wgpu("the_ngp_model_agrees_on_wgpu");
    let (rgb_n, g_n) = ngp_probe(Backend::Ndarray);
    let scale = g_n.iter().fold(0.0f32, |m, g| m.max(g.abs()));
    let (rgb_w, g_w) = ngp_probe(Backend::Wgpu);
    assert!(max_abs_diff(&rgb_w, &rgb_n) < 1e-5, "rgb ndarray vs wgpu");
    let d = max_abs_diff(&g_w, &g_n);
    let worst = g_w
        .iter()
        .zip(&g_n)
        .enumerate()
        .max_by(|a, b| (a.1.0 - a.1.1).abs().total_cmp(&(b.1.0 - b.1.1).abs()))
        .map(|(i, (a, b))| (i, *a, *b));
    assert!(
        d < 1e-4 * scale,
        "table gradient ndarray vs wgpu: max |Δ| {d} (scale {scale}, worst {worst:?}, nonzero {} vs {})",
        g_w.iter().filter(|g| **g != 0.0).count(),
        g_n.iter().filter(|g| **g != 0.0).count()
    );
}

/// A render chunk whose samples pass the model's render budget is rendered in several calls
/// (each stopping after the ray that reaches the budget), and the image is the one that chunks
/// small enough for a single call each give. Before the budget, a lego-ngp validation chunk
/// through a still-full occupancy grid marched 2.4 M samples in one call, whose features (153
/// MB) wgpu could not allocate.
#[test]
fn a_render_chunk_past_the_sample_budget_is_split_and_renders_the_same_image() {
    use nerf_core::eval::render_batch;
    use nerf_core::models::nerfw::Appearance;
    use nerf_core::models::{ForwardOptions, SceneModel};

    let sets = ["data.image_size=96".to_string()];
    let config = load_config(&repo_root().join("configs/quickstart-ngp.toml"), &sets).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train");
    let device = Device::flex();
    // Fresh: every occupancy cell is occupied, as at a fit's first validation.
    let model = nerf_core::models::ngp::NgpModelConfig::from_run(&config, &train).init(&device);
    let (w, h) = (train.frames[0].image.width, train.frames[0].image.height);
    let rays = train.image_rays(0, 0, w * h);
    let budget = model.render_sample_budget();
    let max_samples = model.config.max_samples;
    let marched = model.march(&rays, 0, None).len();
    eprintln!("a {w}x{h} frame marches {marched} samples; the render budget is {budget}");
    assert!(marched > 2 * budget, "the frame marches {marched} samples, the budget is {budget}: no split to test");
    let scene = SceneModel::Ngp(model);
    // One call with the budget renders the first rays only, and stops within a ray of it.
    let options = ForwardOptions { sample_budget: budget, ..ForwardOptions::default() };
    let first = scene.forward(&rays, &device, &options, None);
    assert!(first.rays > 0 && first.rays < rays.len(), "{} of {} rays", first.rays, rays.len());
    assert!(first.marched >= budget && first.marched < budget + max_samples, "{} samples", first.marched);
    // The whole frame as one chunk (split by the budget) against chunks that never reach it.
    let whole = render_batch(&scene, &rays, w, h, rays.len(), &device, &Appearance::Mean);
    let small = render_batch(&scene, &rays, w, h, budget / max_samples, &device, &Appearance::Mean);
    assert_eq!(whole.rgb.pixels.len(), w * h * 3);
    assert!(max_abs_diff(&whole.rgb.pixels, &small.rgb.pixels) <= 1e-6, "rgb");
    assert!(max_abs_diff(&whole.depth, &small.depth) <= 1e-5, "depth");
    assert!(max_abs_diff(&whole.opacity, &small.opacity) <= 1e-6, "opacity");
    // The render is not trivially constant: an untrained field still absorbs somewhere.
    assert!(whole.opacity.iter().any(|&o| o > 0.01), "some opacity");
}

#[test]
fn pose_corrections_move_training_rays_only_and_renders_use_the_poses_as_given() {
    // The held-out protocol of `[train.pose]`: a render (eval, render, view) ignores the
    // corrections; a training step moves each ray by its image's correction.
    let sets = ["data.image_size=32".to_string(), "train.pose.enabled=true".to_string()];
    let config = load_config(&repo_root().join("configs/quickstart-ngp.toml"), &sets).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train");
    let device = Device::flex();
    let shape = nerf_core::models::ngp::NgpModelConfig::from_run(&config, &train);
    assert_eq!(shape.pose_images, Some(train.frames.len()));
    let mut model = shape.init(&device);
    let images = train.frames.len();
    // Image 0 rotated by 0.05 rad about z and moved; the others keep the mean-free rest.
    let mut values = vec![0.0f32; images * 6];
    values[2] = 0.05 * images as f32;
    values[3] = 0.1 * images as f32;
    let pose = model.pose.as_mut().expect("pose corrections");
    pose.corrections = Param::from_tensor(Tensor::from_data(TensorData::new(values, [images, 6]), &device));
    let rays = train.image_rays(0, 0, 32 * 32);
    let corrected = model.pose.as_ref().expect("pose").correct_host(&rays);
    assert!(max_abs_diff(&corrected.origins, &rays.origins) > 0.09, "the training ray moves");
    let plain = nerf_core::models::ngp::NgpModelConfig { pose_images: None, ..model.config.clone() }.init(&device);
    let plain = nerf_core::models::SceneModel::Ngp(nerf_core::models::ngp::NgpModel {
        field: model.field.clone(),
        pose: None,
        ..plain
    });
    let scene = nerf_core::models::SceneModel::Ngp(model);
    let render = nerf_core::models::ForwardOptions::render(nerf_core::models::nerfw::appearance::Appearance::Mean);
    let a: Vec<f32> = scene.forward(&rays, &device, &render, None).render.rgb.into_data().iter::<f32>().collect();
    let b: Vec<f32> = plain.forward(&rays, &device, &render, None).render.rgb.into_data().iter::<f32>().collect();
    assert_eq!(a, b, "a render uses the poses as given");
    let step = nerf_core::models::ForwardOptions {
        train_poses: true,
        ..nerf_core::models::ForwardOptions::render(nerf_core::models::nerfw::appearance::Appearance::Mean)
    };
    let c: Vec<f32> = scene.forward(&rays, &device, &step, None).render.rgb.into_data().iter::<f32>().collect();
    let d: Vec<f32> = plain.forward(&corrected, &device, &render, None).render.rgb.into_data().iter::<f32>().collect();
    assert!(max_abs_diff(&c, &d) < 1e-5, "a training step renders the corrected rays");
    assert!(max_abs_diff(&c, &a) > 1e-4, "and they differ from the given ones");
}

/// The pose corrections' gradient after one training forward pass and a loss, on `backend`.
fn pose_gradient(backend: Backend) -> Vec<f32> {
    let sets = ["data.image_size=32".to_string(), "train.pose.enabled=true".to_string()];
    let config = load_config(&repo_root().join("configs/quickstart-ngp.toml"), &sets).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train");
    let device = nerf_cli::backend::device(backend).autodiff();
    let mut model = nerf_core::models::ngp::NgpModelConfig::from_run(&config, &train).init(&device);
    let images = train.frames.len();
    let values: Vec<f32> = (0..images * 6).map(|i| 0.004 * ((i * 7 % 11) as f32 - 5.0)).collect();
    let pose = model.pose.as_mut().expect("pose corrections");
    pose.corrections = Param::from_tensor(Tensor::from_data(TensorData::new(values, [images, 6]), &device));
    let rays = train.sample_rays(&mut Rng::new(4, 0), 512, nerf_data::BatchOptions::default());
    let options = nerf_core::models::ForwardOptions {
        train_poses: true,
        ..nerf_core::models::ForwardOptions::render(nerf_core::models::nerfw::appearance::Appearance::Mean)
    };
    let out = model.forward(&rays, &options, None);
    let target = Tensor::<2>::from_data(TensorData::new(rays.colors[..out.rays * 3].to_vec(), [out.rays, 3]), &device);
    let grads = (out.render.rgb - target).powf_scalar(2.0).mean().backward();
    let corrections = model.pose.as_ref().expect("pose").corrections.val();
    corrections.grad(&grads).expect("the corrections have a gradient").into_data().iter::<f32>().collect()
}

#[test]
fn the_pose_gradient_agrees_on_flex_and_ndarray() {
    let (a, b) = (pose_gradient(Backend::Flex), pose_gradient(Backend::Ndarray));
    let scale = a.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(scale > 1e-9 && a.iter().all(|v| v.is_finite()), "no pose gradient: {a:?}");
    let d = max_abs_diff(&a, &b);
    assert!(d <= 1e-3 * scale, "flex vs ndarray: max |Δ| {d} of {scale}");
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_pose_gradient_agrees_on_wgpu() {
    require_wgpu("the_pose_gradient_agrees_on_wgpu");
    let (a, b) = (pose_gradient(Backend::Flex), pose_gradient(Backend::Wgpu));
    let scale = a.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    let d = max_abs_diff(&a, &b);
    eprintln!("pose gradient, flex vs wgpu: max |Δ| {d:.3e} of {scale:.3e}");
    assert!(scale > 1e-9 && d <= 1e-2 * scale, "flex vs wgpu: max |Δ| {d} of {scale}");
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn culling_the_cells_no_camera_sees_never_takes_a_training_rays_sample() {
    // The fox (a real capture, its ±6 box): the cells `cull_unseen` marks are many, and no
    // training ray has a sample in one (the oracle: march every border pixel and a lattice
    // of pixels of every training view through an all-occupied grid), bounded or contracted.
    use nerf_core::models::ngp::visibility::seen_cells;
    use nerf_core::models::ngp::{MarchOptions, OccupancyGrid, SceneContraction, march};
    use nerf_data::formats::instant_ngp::load_instant_ngp;
    use nerf_data::{DataSection, RayBatchCpu, Split};
    let root = nerf_tests::shared_data("culling_the_cells_no_camera_sees", "instant_ngp/fox");
    let opts = DataSection { skip_missing: true, downscale: 8, ..DataSection::default() };
    let train = load_instant_ngp(&root, Split::Train, &opts).expect("fox");
    let cameras: Vec<nerf_data::Camera> = train.frames.iter().map(|f| f.camera.clone()).collect();
    let mut rays = RayBatchCpu::default();
    for cam in &cameras {
        for row in 0..cam.height {
            for col in 0..cam.width {
                let border = row == 0 || col == 0 || row + 1 == cam.height || col + 1 == cam.width;
                if border || (row % 16 == 3 && col % 16 == 5) {
                    let (o, d) = cam.pixel_ray(row, col);
                    rays.origins.extend_from_slice(&o);
                    rays.directions.extend_from_slice(&d);
                    rays.near.push(train.near);
                    rays.far.push(train.far);
                }
            }
        }
    }
    let aabb = train.scene_box;
    for contracted in [false, true] {
        let contraction = contracted.then(|| SceneContraction::new(&aabb));
        let mut grid = OccupancyGrid::new(64, aabb, 1.0, 0.9);
        grid.mark_unseen(&seen_cells(&grid, contraction.as_ref(), &cameras));
        let unseen = grid.unseen_cells();
        eprintln!("contracted {contracted}: {unseen} of {} cells unseen", grid.cells());
        // Measured: 1 683 of 262 144 in the box (the fox's cameras see nearly all of it),
        // many more contracted (the shell behind the cameras).
        assert!(unseen > 0 && unseen < grid.cells(), "{unseen}");
        let step = 0.5 * (aabb.max[0] - aabb.min[0]) / 64.0;
        let options = MarchOptions { step, max_samples: 4096, sample_budget: 0, contraction, cone_angle: 0.0 };
        let samples = march(&rays, &aabb, None, options, None);
        assert!(samples.len() > 100 * rays.len() / 2, "{} samples", samples.len());
        for (i, p) in samples.positions.chunks_exact(3).enumerate() {
            let cell = grid.cell_of([p[0], p[1], p[2]]);
            assert!(cell.is_none_or(|c| grid.density[c] >= 0.0), "sample {i} at {p:?} lies in an unseen cell");
        }
    }
}

#[test]
fn the_distortion_loss_is_a_training_regulariser_that_renders_never_carry() {
    // quickstart-sky's model with the loss on: a training forward returns the weighted loss,
    // finite and positive, whose gradient reaches the hash table; a render (no rng) and a
    // model with the loss off return none. The weight scales it exactly.
    let mut config = load_config(&repo_root().join("configs/quickstart-sky.toml"), &[]).expect("preset").config;
    let train = nerf_data::load_split(&config.data, nerf_data::Split::Train).expect("train");
    let device = Device::flex().autodiff();
    let rays = train.image_rays(0, 200, 300);
    let options = nerf_core::models::ForwardOptions { early_stop: false, ..Default::default() };
    let mut losses = Vec::new();
    for weight in [0.0f32, 0.01, 0.03] {
        config.model.ngp.distortion = weight;
        let model = nerf_core::models::ngp::NgpModelConfig::from_run(&config, &train).init(&device);
        let render = model.forward(&rays, &options, None);
        assert!(render.regulariser.is_none(), "a render carries no regulariser");
        let out = model.forward(&rays, &options, Some(&mut Rng::new(3, 3)));
        match out.regulariser {
            None => assert_eq!(weight, 0.0, "weight {weight}: no regulariser"),
            Some(r) => {
                let value = tensor_values(r.clone())[0];
                let grads = r.backward();
                let table = model.field.position_encoding.hash().expect("hash").table.val();
                let g = tensor_values(table.grad(&grads).expect("the loss reaches the table"));
                assert!(value.is_finite() && value > 0.0 && g.iter().any(|v| *v != 0.0), "{value}");
                losses.push(value / weight);
            }
        }
    }
    // Same seed, same rays, same weights: the loss per unit weight is the same.
    assert!((losses[0] - losses[1]).abs() < 1e-4 * losses[0], "{losses:?}");
}
