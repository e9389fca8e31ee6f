//! NeRF in the Wild (the model): the static + transient composite, appearance latents that
//! change colour and nothing else, the test-time latent fit, the left-half protocol, and
//! backend agreement. The wild-data transform is tested in `wild_data.rs`.

use burn::prelude::*;
use nerf_core::config::{Backend, RunConfig, load_config};
use nerf_core::eval::{LatentFit, fit_appearance, render_frame};
use nerf_core::models::nerfw::Appearance;
use nerf_core::models::nerfw::{TransientSamples, render_packed_nerfw};
use nerf_core::models::ngp::NgpModelConfig;
use nerf_core::models::{ForwardOptions, SceneModel, SceneModelConfig};
use nerf_core::render::render_packed;
use nerf_data::Rng;
use nerf_data::load_split;
use nerf_data::{ByteImage, SceneSplit, Split};
use nerf_tests::{max_abs_diff, repo_root, require_wgpu, tensor_values};

/// Ragged rays: 3, 0, 1 and 5 samples.
const RAY_START: [usize; 5] = [0, 3, 3, 4, 9];
const BG: [f32; 3] = [0.2, 0.5, 0.9];
const BETA_MIN: f32 = 0.03;

struct Inputs {
    sigma: Vec<f32>,
    rgb: Vec<f32>,
    sigma_t: Vec<f32>,
    rgb_t: Vec<f32>,
    beta: Vec<f32>,
    t: Vec<f32>,
    delta: Vec<f32>,
}

fn inputs() -> Inputs {
    let mut rng = Rng::new(33, 2);
    let mut draw = |n: usize, lo: f64, hi: f64| -> Vec<f32> { (0..n).map(|_| rng.uniform_in(lo, hi) as f32).collect() };
    Inputs {
        sigma: draw(9, 0.0, 3.0),
        rgb: draw(27, 0.0, 1.0),
        sigma_t: draw(9, 0.0, 2.0),
        rgb_t: draw(27, 0.0, 1.0),
        beta: draw(9, 0.1, 1.0),
        t: (0..9).map(|i| 1.0 + 0.1 * i as f32).collect(),
        delta: draw(9, 0.05, 0.4),
    }
}

/// The closed form on the CPU in f64: `Tᵢ = Π_{j<i} e^{−(σ_s+σ_τ)δ}`, colour
/// `Σ Tᵢ(α_s c_s + α_τ c_τ) + T_end·bg`, `β̂ = Σ Tᵢ α_τ β + β_min`. Returns (rgb, β̂) per ray.
fn nerfw_cpu(x: &Inputs, sigma_t: &[f32]) -> (Vec<f64>, Vec<f64>) {
    let (mut rgb, mut beta) = (Vec::new(), Vec::new());
    for r in 0..4 {
        let (mut transmittance, mut c, mut b) = (1.0f64, [0.0f64; 3], 0.0f64);
        for i in RAY_START[r]..RAY_START[r + 1] {
            let d = f64::from(x.delta[i]);
            let (a_s, a_t) = (1.0 - (-f64::from(x.sigma[i]) * d).exp(), 1.0 - (-f64::from(sigma_t[i]) * d).exp());
            for k in 0..3 {
                c[k] += transmittance * (a_s * f64::from(x.rgb[i * 3 + k]) + a_t * f64::from(x.rgb_t[i * 3 + k]));
            }
            b += transmittance * a_t * f64::from(x.beta[i]);
            transmittance *= (-(f64::from(x.sigma[i]) + f64::from(sigma_t[i])) * d).exp();
        }
        rgb.extend((0..3).map(|k| c[k] + transmittance * f64::from(BG[k])));
        beta.push(b + f64::from(BETA_MIN));
    }
    (rgb, beta)
}

struct NerfwProbe {
    rgb: Vec<f32>,
    beta: Vec<f32>,
    depth: Vec<f32>,
    opacity: Vec<f32>,
    static_rgb: Vec<f32>,
    d_sigma_t: Vec<f32>,
    d_beta: Vec<f32>,
}

/// The wild composite on `backend`, with gradients of `Σ w·rgb + Σ β̂` w.r.t. σ_τ and β.
fn nerfw_probe(backend: Backend, x: &Inputs, sigma_t: &[f32]) -> NerfwProbe {
    let device = nerf_cli::backend::device(backend).autodiff();
    let t1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [v.len()]), &device);
    let t2 = |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [v.len() / 3, 3]), &device);
    let st = t1(sigma_t).require_grad();
    let beta = t1(&x.beta).require_grad();
    let transient = TransientSamples { sigma: st.clone(), rgb: t2(&x.rgb_t), beta: beta.clone() };
    let bg = t2(&BG.repeat(4));
    let out = render_packed_nerfw(t1(&x.sigma), t2(&x.rgb), &transient, BETA_MIN, true, &RAY_START, &x.t, &x.delta, bg);
    let w = t2(&(0..12).map(|i| 0.5 + 0.1 * i as f32).collect::<Vec<_>>());
    let grads = ((out.full.rgb.clone() * w).sum() + out.beta.clone().sum()).backward();
    NerfwProbe {
        rgb: tensor_values(out.full.rgb),
        beta: tensor_values(out.beta),
        depth: tensor_values(out.full.depth),
        opacity: tensor_values(out.full.opacity),
        static_rgb: tensor_values(out.static_only.expect("layers").rgb),
        d_sigma_t: tensor_values(st.grad(&grads).expect("σ_τ gradient")),
        d_beta: tensor_values(beta.grad(&grads).expect("β gradient")),
    }
}

#[test]
fn the_nerfw_composite_is_the_closed_form_and_reduces_to_the_static_render() {
    let x = inputs();
    // σ_τ = 0: the static render exactly, and β̂ = β_min.
    let zero = nerfw_probe(Backend::Flex, &x, &[0.0; 9]);
    let device = Device::flex();
    let t1 = |v: &[f32]| Tensor::<1>::from_data(TensorData::new(v.to_vec(), [v.len()]), &device);
    let t2 = |v: &[f32]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [v.len() / 3, 3]), &device);
    let plain = render_packed(t1(&x.sigma), t2(&x.rgb), &RAY_START, &x.t, &x.delta, t2(&BG.repeat(4)));
    assert!(max_abs_diff(&zero.rgb, &tensor_values(plain.rgb.clone())) < 1e-6, "rgb");
    assert!(max_abs_diff(&zero.depth, &tensor_values(plain.depth)) < 1e-6, "depth");
    assert!(max_abs_diff(&zero.opacity, &tensor_values(plain.opacity)) < 1e-6, "opacity");
    assert!(max_abs_diff(&zero.static_rgb, &tensor_values(plain.rgb)) < 1e-6, "static layer");
    assert!(zero.beta.iter().all(|b| (b - BETA_MIN).abs() < 1e-7), "{:?}", zero.beta);

    // With a transient field: the closed form, and finite differences of it for σ_τ and β.
    let flex = nerfw_probe(Backend::Flex, &x, &x.sigma_t);
    let (rgb, beta) = nerfw_cpu(&x, &x.sigma_t);
    assert!(flex.rgb.iter().zip(&rgb).all(|(a, b)| (f64::from(*a) - b).abs() < 1e-5), "{:?} vs {rgb:?}", flex.rgb);
    assert!(flex.beta.iter().zip(&beta).all(|(a, b)| (f64::from(*a) - b).abs() < 1e-5), "{:?} vs {beta:?}", flex.beta);
    assert_eq!(&flex.rgb[3..6], &BG, "a ray without samples shows the background");
    let weights: Vec<f64> = (0..12).map(|i| 0.5 + 0.1 * i as f64).collect();
    let objective = |x: &Inputs, st: &[f32]| -> f64 {
        let (rgb, beta) = nerfw_cpu(x, st);
        rgb.iter().zip(&weights).map(|(c, w)| c * w).sum::<f64>() + beta.iter().sum::<f64>()
    };
    for i in 0..9 {
        let h = 1e-3f32;
        let (mut p, mut m) = (x.sigma_t.clone(), x.sigma_t.clone());
        p[i] += h;
        m[i] -= h;
        let fd = (objective(&x, &p) - objective(&x, &m)) / f64::from(2.0 * h);
        assert!((fd - f64::from(flex.d_sigma_t[i])).abs() < 1e-3, "σ_τ {i}: fd {fd} vs {}", flex.d_sigma_t[i]);
        let (mut xp, mut xm) = (inputs(), inputs());
        xp.beta[i] += h;
        xm.beta[i] -= h;
        let fd = (objective(&xp, &x.sigma_t) - objective(&xm, &x.sigma_t)) / f64::from(2.0 * h);
        assert!((fd - f64::from(flex.d_beta[i])).abs() < 1e-3, "β {i}: fd {fd} vs {}", flex.d_beta[i]);
    }
    composite_agrees_with_flex(Backend::Ndarray);
}

/// The NeRF-W composite on `backend` equals flex's, values and gradients.
fn composite_agrees_with_flex(backend: Backend) {
    let x = inputs();
    let (flex, other) = (nerfw_probe(Backend::Flex, &x, &x.sigma_t), nerfw_probe(backend, &x, &x.sigma_t));
    for (what, a, b) in [
        ("rgb", &other.rgb, &flex.rgb),
        ("β", &other.beta, &flex.beta),
        ("dσ_τ", &other.d_sigma_t, &flex.d_sigma_t),
        ("dβ", &other.d_beta, &flex.d_beta),
    ] {
        assert!(max_abs_diff(a, b) < 1e-5, "{backend:?} vs flex {what}");
    }
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_nerfw_composite_agrees_on_wgpu() {
    require_wgpu("the_nerfw_composite_agrees_on_wgpu");
    composite_agrees_with_flex(Backend::Wgpu);
}

/// The quickstart-ngp scene and config with NeRF-W latents (`sets` added).
fn nerfw_setup(sets: &[&str]) -> (RunConfig, SceneSplit) {
    let mut all: Vec<String> = vec!["model.nerfw.appearance_dim=8".into(), "model.nerfw.transient_dim=8".into()];
    all.extend(sets.iter().map(|s| s.to_string()));
    let config = load_config(&repo_root().join("configs/quickstart-ngp.toml"), &all).expect("preset").config;
    let train = load_split(&config.data, Split::Train).expect("train");
    (config, train)
}

#[test]
fn an_appearance_latent_changes_color_but_not_density_or_depth() {
    let (config, train) = nerfw_setup(&[]);
    let shape = NgpModelConfig::from_run(&config, &train);
    assert_eq!(shape.field.nerfw.images, train.frames.len());
    let device = Device::flex();
    let model = shape.init(&device);
    let rays = train.image_rays(0, 200, 400);
    let latent = |v: f32| Appearance::Latent(Tensor::from_data(TensorData::new(vec![v; 8], [8]), &device));
    let a = model.forward(&rays, &ForwardOptions::render(latent(1.0)), None);
    let b = model.forward(&rays, &ForwardOptions::render(latent(-1.0)), None);
    let mean = model.forward(&rays, &ForwardOptions::render(Appearance::Mean), None);
    for other in [&b, &mean] {
        assert_eq!(tensor_values(a.render.depth.clone()), tensor_values(other.render.depth.clone()), "depth");
        assert_eq!(tensor_values(a.render.opacity.clone()), tensor_values(other.render.opacity.clone()), "opacity");
        assert_eq!(a.samples, other.samples);
    }
    let (ca, cb) = (tensor_values(a.render.rgb.clone()), tensor_values(b.render.rgb.clone()));
    let hit: Vec<usize> =
        tensor_values(a.render.opacity.clone()).iter().enumerate().filter(|(_, o)| **o > 0.5).map(|(i, _)| i).collect();
    assert!(!hit.is_empty());
    let change = hit
        .iter()
        .map(|i| (0..3).map(|k| (ca[i * 3 + k] - cb[i * 3 + k]).abs()).fold(0.0, f32::max))
        .fold(0.0, f32::max);
    assert!(change > 1e-3, "the latent should change the colour of opaque rays (max change {change})");
    // Novel views are static: no transient parts unless the render is per image.
    assert!(a.transient.is_none() && mean.transient.is_none());
    let per_image = model.forward(&rays, &ForwardOptions::render(Appearance::PerImage), None);
    let parts = per_image.transient.expect("a per-image render of a NeRF-W model has transient parts");
    assert_eq!(tensor_values(parts.beta).len(), rays.len());
}

/// `split` with every image replaced by `model`'s render under `appearance`.
fn rendered_copy(model: &SceneModel, split: &SceneSplit, appearance: &Appearance, device: &Device) -> SceneSplit {
    let mut out = split.clone();
    for i in 0..out.frames.len() {
        let r = render_frame(model, split, i, 4096, device, appearance);
        let f = &mut out.frames[i];
        f.image = ByteImage { width: r.rgb.width, height: r.rgb.height, channels: 3, data: r.rgb.to_rgb8() };
    }
    out
}

#[test]
fn a_latent_fitted_on_the_left_half_recovers_the_appearance_on_the_right_half() {
    // Oracle: the targets are the model's own renders with a known latent z*, so a latent
    // exists that scores (nearly) exactly; the mean latent is far from it.
    let (config, _) = nerfw_setup(&["model.nerfw.transient_dim=0"]);
    let val = load_split(&config.data, Split::Val).expect("val");
    let device = Device::flex();
    let train = load_split(&config.data, Split::Train).expect("train");
    let model = SceneModelConfig::from_run(&config, &train).init(&device.clone().autodiff());
    let z_star: Vec<f32> = (0..8).map(|k| if k % 2 == 0 { 4.0 } else { -4.0 }).collect();
    let target = rendered_copy(
        &model,
        &val,
        &Appearance::Latent(Tensor::from_data(TensorData::new(z_star.clone(), [8]), &device)),
        &device,
    );
    let w = target.frames[0].image.width;
    let fit = LatentFit { steps: 60, lr: 0.05, rays: 512 };
    let z = fit_appearance(&model, &target, 0, 0..w / 2, &fit).expect("the model has latents");
    let score = |a: &Appearance| {
        nerf_core::eval::frame_quality_in(&render_frame(&model, &target, 0, 4096, &device, a), &target, 0, w / 2..w).0
    };
    let fitted = score(&Appearance::Latent(Tensor::from_data(TensorData::new(z.clone(), [8]), &device)));
    let mean = score(&Appearance::Mean);
    eprintln!("right half: mean latent {mean:.2} dB, fitted {fitted:.2} dB; z = {z:?}");
    // Measured: mean latent 30.92 dB, fitted 52.95 dB (flex).
    assert!(fitted > mean + 10.0, "fitted {fitted} dB vs mean {mean} dB");
    assert!(fitted > 40.0, "fitted {fitted} dB");
    // Reproducible: the same fit again gives the same latent.
    assert_eq!(fit_appearance(&model, &target, 0, 0..w / 2, &fit), Some(z));
    // A model without latents has nothing to fit.
    let (plain_cfg, _) = nerfw_setup(&["model.nerfw.transient_dim=0", "model.nerfw.appearance_dim=0"]);
    let plain = SceneModelConfig::from_run(&plain_cfg, &train).init(&device.clone().autodiff());
    assert!(fit_appearance(&plain, &target, 0, 0..w / 2, &fit).is_none());
}

/// Loss and the latent tables' gradients of a per-image NeRF-W render on `backend`.
fn nerfw_model_probe(backend: Backend) -> (Vec<f32>, f32, Vec<f32>, Vec<f32>) {
    let (config, train) = nerfw_setup(&[]);
    let device = nerf_cli::backend::device(backend).autodiff();
    let model = SceneModelConfig::from_run(&config, &train).init(&device);
    let mut rays = train.image_rays(0, 300, 100);
    let more = train.image_rays(3, 300, 100);
    for (field, extra) in [
        (&mut rays.origins, &more.origins),
        (&mut rays.directions, &more.directions),
        (&mut rays.colors, &more.colors),
        (&mut rays.background, &more.background),
        (&mut rays.near, &more.near),
        (&mut rays.far, &more.far),
    ] {
        field.extend_from_slice(extra);
    }
    rays.image.extend_from_slice(&more.image);
    let out = model.forward(&rays, &device, &ForwardOptions::render(Appearance::PerImage), None);
    let target = Tensor::<2>::from_data(TensorData::new(rays.colors.clone(), [rays.len(), 3]), &device);
    let loss = out.loss(target);
    let grads = loss.backward();
    let ngp = model.ngp().expect("ngp");
    let app =
        ngp.field.appearance.as_ref().expect("appearance").latents.val().grad(&grads).expect("appearance gradient");
    let tr = ngp
        .field
        .transient
        .as_ref()
        .expect("transient")
        .latents
        .latents
        .val()
        .grad(&grads)
        .expect("transient gradient");
    (tensor_values(out.render.rgb), loss.into_scalar::<f32>(), tensor_values(app), tensor_values(tr))
}

#[test]
fn the_nerf_w_model_and_its_latent_gradients_agree_across_cpu_backends() {
    let flex = nerfw_model_probe(Backend::Flex);
    // Only the two images the rays come from get latent gradients.
    let rows = |g: &[f32], dim: usize| -> Vec<usize> {
        (0..g.len() / dim).filter(|r| g[r * dim..(r + 1) * dim].iter().any(|v| *v != 0.0)).collect()
    };
    assert_eq!(rows(&flex.2, 8), vec![0, 3]);
    assert_eq!(rows(&flex.3, 8), vec![0, 3]);
    model_agrees_with_flex(Backend::Ndarray, &flex);
}

/// The NeRF-W model's render, loss and latent gradients on `backend` equal `flex`'s.
fn model_agrees_with_flex(backend: Backend, flex: &(Vec<f32>, f32, Vec<f32>, Vec<f32>)) {
    let other = nerfw_model_probe(backend);
    let scale = |g: &[f32]| g.iter().fold(0.0f32, |m, v| m.max(v.abs()));
    assert!(max_abs_diff(&other.0, &flex.0) < 1e-5, "{backend:?} rgb");
    assert!((other.1 - flex.1).abs() < 1e-4 * flex.1.abs().max(1.0), "{backend:?} loss {} vs {}", other.1, flex.1);
    assert!(max_abs_diff(&other.2, &flex.2) < 1e-4 * scale(&flex.2), "{backend:?} appearance gradient");
    assert!(max_abs_diff(&other.3, &flex.3) < 1e-4 * scale(&flex.3), "{backend:?} transient gradient");
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn the_nerf_w_model_agrees_on_wgpu() {
    require_wgpu("the_nerf_w_model_agrees_on_wgpu");
    model_agrees_with_flex(Backend::Wgpu, &nerfw_model_probe(Backend::Flex));
}

#[test]
fn the_left_half_protocol_scores_only_the_right_half() {
    // A render equal to the target on the right half and black on the left: the right half
    // scores as a perfect match, the whole image does not.
    let (config, _) = nerfw_setup(&[]);
    let val = load_split(&config.data, Split::Val).expect("val");
    let target = val.frames[0].image.composite(val.background).round_trip_8bit();
    let (w, h) = (target.width, target.height);
    let mut pixels = target.pixels.clone();
    for r in 0..h {
        for c in 0..w / 2 {
            pixels[(r * w + c) * 3..(r * w + c) * 3 + 3].fill(0.0);
        }
    }
    let render = nerf_core::eval::FrameRender {
        rgb: nerf_data::ImageData::new(w, h, pixels),
        depth: vec![0.0; w * h],
        opacity: vec![1.0; w * h],
        layers: None,
    };
    let (right, right_ssim) = nerf_core::eval::frame_quality_in(&render, &val, 0, w / 2..w);
    let (whole, _) = nerf_core::eval::frame_quality(&render, &val, 0);
    assert!(right > 90.0 && right_ssim.is_some_and(|s| s > 0.999), "right half {right} dB, SSIM {right_ssim:?}");
    assert!(whole < 15.0, "whole image {whole} dB");
}
