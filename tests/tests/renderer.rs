//! Volume renderer, sampler and NeRF field: finite-difference gradients, numerical stability,
//! and the backend swap (ndarray against wgpu, tight tolerances).

use burn::module::{Module, ModuleVisitor, Param};
use burn::prelude::*;
use burn::tensor::Gradients;
use nerf_core::config::Backend;
use nerf_core::models::nerf::{NerfFieldConfig, NerfModelConfig};
use nerf_core::render::RayBatch;
use nerf_core::render::render_rays;
use nerf_data::Rng;
use nerf_tests::{require_wgpu, tensor_values};

const S: usize = 6;

fn t_values() -> Vec<f32> {
    vec![1.0, 1.3, 1.45, 2.0, 2.6, 2.7]
}

/// L(σ, c) = Σ a·rgb + b·depth + e·opacity for fixed random a, b, e, one ray.
fn objective(sigma: &[f32], colors: &[f32], device: &Device) -> (f32, Vec<f32>, Vec<f32>) {
    let sig = Tensor::<2>::from_data(TensorData::new(sigma.to_vec(), [1, S]), device).require_grad();
    let col = Tensor::<3>::from_data(TensorData::new(colors.to_vec(), [1, S, 3]), device).require_grad();
    let t = Tensor::<2>::from_data(TensorData::new(t_values(), [1, S]), device);
    let norm = Tensor::<2>::from_data(TensorData::new(vec![1.3f32], [1, 1]), device);
    let bg = Tensor::<2>::from_data(TensorData::new(vec![0.9f32, 0.5, 0.1], [1, 3]), device);
    let out = render_rays(sig.clone(), col.clone(), t, norm, bg);
    let a = Tensor::<2>::from_data(TensorData::new(vec![0.7f32, -1.1, 0.4], [1, 3]), device);
    let l = (out.rgb * a).sum() + out.depth.sum() * 0.3 + out.opacity.sum() * -0.8;
    let grads = l.backward();
    let gs = tensor_values(sig.grad(&grads).expect("dσ"));
    let gc = tensor_values(col.grad(&grads).expect("dc"));
    (l.into_scalar::<f32>(), gs, gc)
}

#[test]
fn renderer_gradients_match_finite_differences() {
    let device = Device::flex().autodiff();
    let mut rng = Rng::new(5, 0);
    let sigma: Vec<f32> = (0..S).map(|_| rng.uniform_in(0.1, 2.0) as f32).collect();
    let colors: Vec<f32> = (0..S * 3).map(|_| rng.uniform() as f32).collect();
    let (_, gs, gc) = objective(&sigma, &colors, &device);
    let h = 1e-2f32;
    let fd = |i: usize, is_sigma: bool| {
        let (mut sp, mut sm, mut cp, mut cm) = (sigma.clone(), sigma.clone(), colors.clone(), colors.clone());
        if is_sigma {
            sp[i] += h;
            sm[i] -= h;
        } else {
            cp[i] += h;
            cm[i] -= h;
        }
        (objective(&sp, &cp, &device).0 - objective(&sm, &cm, &device).0) / (2.0 * h)
    };
    // Central differences in f32 with h = 1e-2: truncation O(h²·L''') ≈ 1e-4, rounding
    // ≈ 1e-7/h = 1e-5. Tolerance 2e-3 + 1 % of the gradient.
    for i in 0..S {
        let want = fd(i, true);
        assert!((gs[i] - want).abs() < 2e-3 + 0.01 * want.abs(), "dL/dσ[{i}]: {} vs fd {want}", gs[i]);
    }
    for i in 0..S * 3 {
        let want = fd(i, false);
        assert!((gc[i] - want).abs() < 2e-3 + 0.01 * want.abs(), "dL/dc[{i}]: {} vs fd {want}", gc[i]);
    }
    assert!(gs.iter().any(|g| g.abs() > 1e-3) && gc.iter().any(|g| g.abs() > 1e-3));
}

#[test]
fn extreme_densities_and_degenerate_intervals_stay_finite() {
    let device = Device::flex().autodiff();
    let cases: Vec<(Vec<f32>, Vec<f32>)> = vec![
        (vec![1e6; S], t_values()),                       // huge density everywhere
        (vec![0.0; S], t_values()),                       // empty ray (misses the scene)
        (vec![0.0, 1e6, 0.0, 1e6, 5.0, 0.0], t_values()), // mixed
        (vec![3.0; S], vec![2.0; S]),                     // zero-length intervals
        (vec![1e6, 0.0, 1e6, 0.0, 1e6, 1e6], vec![0.0, 0.0, 1.0, 1.0, 1.0, 1e6]),
    ];
    for (sigma, t) in cases {
        let sig = Tensor::<2>::from_data(TensorData::new(sigma.clone(), [1, S]), &device).require_grad();
        let col = Tensor::<3>::full([1, S, 3], 0.5, &device).require_grad();
        let tt = Tensor::<2>::from_data(TensorData::new(t.clone(), [1, S]), &device);
        let out =
            render_rays(sig.clone(), col.clone(), tt, Tensor::ones([1, 1], &device), Tensor::ones([1, 3], &device));
        let weights = out.weights.clone().expect("render_rays lays out its weights");
        let loss = out.rgb.clone().sum() + out.depth.clone().sum() + out.opacity.clone().sum() + weights.clone().sum();
        let grads = loss.backward();
        let mut all = tensor_values(out.rgb.clone());
        all.extend(tensor_values(out.depth.clone()));
        all.extend(tensor_values(out.opacity.clone()));
        all.extend(tensor_values(weights));
        all.extend(tensor_values(sig.grad(&grads).expect("dσ")));
        all.extend(tensor_values(col.grad(&grads).expect("dc")));
        assert!(all.iter().all(|v| v.is_finite()), "σ {sigma:?} t {t:?}: {all:?}");
        let opacity = tensor_values(out.opacity)[0];
        assert!((0.0..=1.0 + 1e-6).contains(&opacity));
        if sigma.iter().all(|s| *s == 0.0) {
            assert_eq!(opacity, 0.0);
            assert_eq!(tensor_values(out.rgb), vec![1.0; 3], "an empty ray shows the background");
        }
    }
}

struct Grads<'a>(&'a Gradients, Vec<Vec<f32>>);

impl ModuleVisitor for Grads<'_> {
    fn visit_float<const D: usize>(&mut self, p: &Param<Tensor<D>>) {
        if let Some(g) = p.val().grad(self.0) {
            self.1.push(tensor_values(g));
        }
    }
}

fn max_diff(a: &[f32], b: &[f32]) -> f32 {
    assert_eq!(a.len(), b.len());
    a.iter().zip(b).map(|(x, y)| (x - y).abs()).fold(0.0, f32::max)
}

/// Runs a small coarse+fine NeRF at evaluation sampling and returns (rgb, depth, grads).
fn nerf_probe(device: &Device) -> (Vec<f32>, Vec<f32>, Vec<Vec<f32>>) {
    let device = device.clone().autodiff();
    let config = NerfModelConfig {
        field: NerfFieldConfig::new().with_width(32).with_depth(4).with_skips(vec![2]).with_seed(7),
        coarse_samples: 16,
        fine_samples: 16,
        ..NerfModelConfig::default()
    };
    let model = config.init(&device);
    let rays = 8;
    let mut rng = Rng::new(2, 0);
    let o: Vec<f32> = (0..rays * 3).map(|_| rng.uniform_in(-0.2, 0.2) as f32).collect();
    let d: Vec<f32> = (0..rays).flat_map(|i| [0.1 * i as f32 - 0.4, 0.05, -1.0]).collect();
    let batch = RayBatch {
        origins: Tensor::from_data(TensorData::new(o, [rays, 3]), &device),
        directions: Tensor::from_data(TensorData::new(d, [rays, 3]), &device),
        near: Tensor::full([rays, 1], 0.5, &device),
        far: Tensor::full([rays, 1], 2.5, &device),
        background: Tensor::ones([rays, 3], &device),
    };
    let out = model.forward(&batch, None);
    let target = Tensor::<2>::full([rays, 3], 0.3, &device);
    let grads = out.loss(target).backward();
    let mut g = Grads(&grads, Vec::new());
    model.visit(&mut g);
    (tensor_values(out.best().rgb.clone()), tensor_values(out.best().depth.clone()), g.1)
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn nerf_model_backend_swap_ndarray_vs_wgpu() {
    require_wgpu("nerf_model_backend_swap_ndarray_vs_wgpu");
    let a = nerf_probe(&nerf_cli::backend::device(Backend::Ndarray));
    let b = nerf_probe(&nerf_cli::backend::device(Backend::Wgpu));
    let drgb = max_diff(&a.0, &b.0);
    let ddepth = max_diff(&a.1, &b.1);
    eprintln!("nerf ndarray vs wgpu: rgb {drgb:.2e}, depth {ddepth:.2e}");
    assert!(drgb < 1e-5, "rgb differs by {drgb}");
    // Depth sums t·w over the merged samples; the sort and the pdf inversion keep it tight.
    assert!(ddepth < 1e-4, "depth differs by {ddepth}");
    assert_eq!(a.2.len(), b.2.len());
    assert!(a.2.len() >= 20);
    for (i, (ga, gb)) in a.2.iter().zip(&b.2).enumerate() {
        let scale = ga.iter().fold(0.0f32, |m, v| m.max(v.abs())).max(1e-3);
        let d = max_diff(ga, gb);
        assert!(d / scale < 1e-3 && d < 1e-4, "gradient {i}: max |diff| {d} (scale {scale})");
    }
}

#[test]
fn nerf_model_flex_vs_ndarray() {
    let a = nerf_probe(&nerf_cli::backend::device(Backend::Ndarray));
    let b = nerf_probe(&nerf_cli::backend::device(Backend::Flex));
    assert!(max_diff(&a.0, &b.0) < 1e-5);
    assert_eq!(a.2.len(), b.2.len());
    assert!(a.2.len() >= 20, "only {} gradients", a.2.len());
    for (ga, gb) in a.2.iter().zip(&b.2) {
        assert!(max_diff(ga, gb) < 1e-4);
    }
}

/// Training wiring: Adam through both passes (jittered samples, importance sampling, the
/// renderer) fits a constant colour in front of a white background: the fine loss must fall
/// by over 10× and both fields must learn.
#[test]
fn nerf_model_fits_a_constant_color_through_both_passes() {
    use burn::optim::{AdamConfig, GradientsParams};
    let device = Device::flex().autodiff();
    let config = NerfModelConfig {
        field: NerfFieldConfig::new().with_width(32).with_depth(2).with_skips(vec![]).with_seed(1),
        coarse_samples: 16,
        fine_samples: 16,
        ..NerfModelConfig::default()
    };
    let mut model = config.init(&device);
    let rays = 64;
    let mut rng = Rng::new(4, 0);
    let d: Vec<f32> = (0..rays).flat_map(|_| [0.0f32, 0.0, -1.0]).collect();
    let o: Vec<f32> = (0..rays * 3).map(|_| rng.uniform_in(-0.5, 0.5) as f32).collect();
    let batch = RayBatch {
        origins: Tensor::from_data(TensorData::new(o, [rays, 3]), &device),
        directions: Tensor::from_data(TensorData::new(d, [rays, 3]), &device),
        near: Tensor::full([rays, 1], 0.5, &device),
        far: Tensor::full([rays, 1], 2.0, &device),
        background: Tensor::ones([rays, 3], &device),
    };
    let target = Tensor::<2>::from_data(TensorData::new(vec![0.2f32, 0.4, 0.6], [1, 3]), &device).expand([rays, 3]);
    let eval_loss = |m: &nerf_core::models::nerf::NerfModel| -> (f32, f32) {
        let out = m.forward(&batch, None);
        let mse = |r: &nerf_core::render::RenderOutput| {
            (r.rgb.clone() - target.clone()).powf_scalar(2.0).mean().into_scalar::<f32>()
        };
        (mse(&out.coarse), mse(out.fine.as_ref().expect("fine pass")))
    };
    let (c0, f0) = eval_loss(&model);
    let mut optim = AdamConfig::new().init();
    let mut train_rng = Rng::new(9, 1);
    for _ in 0..150 {
        let out = model.forward(&batch, Some(&mut train_rng));
        let grads = GradientsParams::from_grads(out.loss(target.clone()).backward(), &model);
        model = optim.step(5e-3, model, grads);
    }
    let (c1, f1) = eval_loss(&model);
    eprintln!("coarse {c0:.4} → {c1:.5}, fine {f0:.4} → {f1:.5}");
    assert!(f1 < f0 / 10.0 && c1 < c0 / 10.0, "coarse {c0} → {c1}, fine {f0} → {f1}");
}
