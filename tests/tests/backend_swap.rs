//! (b) Backend swap: one config, the same initial weights (drawn on the CPU from the seed),
//! ndarray against wgpu: forward within 1e-5, gradients within 1e-4, and 20 Adam steps within a
//! measured loose tolerance. flex against ndarray always runs (no driver needed).
//!
//! Measured on this project's 2-core machine (Mesa lavapipe 22.3.6, image-pe preset, 32×32
//! inputs): forward max |Δ| 1.2e-7 (ndarray vs wgpu), 8.9e-8 (ndarray vs flex); after 20 Adam
//! steps at lr 5e-3 the outputs differ by max |Δ| 9.6e-3 and the losses by 0.2 % (reduction
//! order differs per backend and Adam's early, sign-like updates amplify it). The loose bars:
//! 0.05 on outputs in [0, 1] (5× the measured drift) and equal loss within 5 %.

use burn::module::{Module, ModuleVisitor, Param};
use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::Gradients;
use nerf_core::config::{Backend, RunConfig, load_config};
use nerf_core::field::{CoordinateField, CoordinateFieldConfig};
use nerf_data::procedural_image;
use nerf_tests::{max_abs_diff, repo_root, require_wgpu, tensor_values};

fn preset() -> RunConfig {
    load_config(&repo_root().join("configs/image-pe.toml"), &[]).expect("preset").config
}

fn inputs(device: &Device) -> (Tensor<2>, Tensor<2>) {
    let img = procedural_image(32);
    let n = img.len();
    (
        Tensor::from_data(TensorData::new(img.coordinates(), [n, 2]), device),
        Tensor::from_data(TensorData::new(img.pixels.clone(), [n, 3]), device),
    )
}

struct GradCollector<'a> {
    grads: &'a Gradients,
    out: Vec<Vec<f32>>,
}

impl ModuleVisitor for GradCollector<'_> {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        if let Some(g) = param.val().grad(self.grads) {
            self.out.push(tensor_values(g));
        }
    }
}

struct ValueCollector {
    out: Vec<Vec<f32>>,
}

impl ModuleVisitor for ValueCollector {
    fn visit_float<const D: usize>(&mut self, param: &Param<Tensor<D>>) {
        self.out.push(tensor_values(param.val()));
    }
}

struct Probe {
    params: Vec<Vec<f32>>,
    forward: Vec<f32>,
    grads: Vec<Vec<f32>>,
}

fn probe(config: &RunConfig, device: &Device) -> Probe {
    let device = device.clone().autodiff();
    let model: CoordinateField = CoordinateFieldConfig::from_run(config, 2, 3).init(&device);
    let mut values = ValueCollector { out: Vec::new() };
    model.visit(&mut values);
    let (x, y) = inputs(&device);
    let pred = model.forward(x);
    let loss = (pred.clone() - y).powf_scalar(2.0).mean();
    let grads = loss.backward();
    let mut collector = GradCollector { grads: &grads, out: Vec::new() };
    model.visit(&mut collector);
    Probe { params: values.out, forward: tensor_values(pred), grads: collector.out }
}

fn compare(a: &Probe, b: &Probe, what: &str) {
    assert_eq!(a.params, b.params, "{what}: initial weights must be bit-identical");
    let f = max_abs_diff(&a.forward, &b.forward);
    assert!(f < 1e-5, "{what}: forward max |diff| {f}");
    assert_eq!(a.grads.len(), b.grads.len(), "{what}: gradient count");
    assert!(a.grads.len() >= 8, "{what}: expected a gradient for every weight and bias");
    for (i, (ga, gb)) in a.grads.iter().zip(&b.grads).enumerate() {
        let d = max_abs_diff(ga, gb);
        assert!(d < 1e-4, "{what}: gradient {i} max |diff| {d}");
        assert!(ga.iter().any(|v| *v != 0.0), "{what}: gradient {i} is all zero");
    }
    eprintln!("{what}: forward max |diff| {f:.2e}");
}

fn train(config: &RunConfig, device: &Device, steps: usize) -> (Vec<f32>, f32) {
    let device = device.clone().autodiff();
    let mut model = CoordinateFieldConfig::from_run(config, 2, 3).init(&device);
    let mut optim = AdamConfig::new().init();
    let (x, y) = inputs(&device);
    let mut last = 0.0;
    for _ in 0..steps {
        let loss = (model.forward(x.clone()) - y.clone()).powf_scalar(2.0).mean();
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        last = loss.into_scalar::<f32>();
        model = optim.step(config.train.lr, model, grads);
    }
    (tensor_values(model.valid().forward(x.inner())), last)
}

fn devices(a: Backend, b: Backend) -> (Device, Device) {
    (nerf_cli::backend::device(a), nerf_cli::backend::device(b))
}

#[test]
fn flex_matches_ndarray_forward_and_gradients() {
    let config = preset();
    let (a, b) = devices(Backend::Ndarray, Backend::Flex);
    compare(&probe(&config, &a), &probe(&config, &b), "ndarray vs flex");
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn wgpu_matches_ndarray_forward_and_gradients() {
    require_wgpu("wgpu_matches_ndarray_forward_and_gradients");
    let config = preset();
    let (a, b) = devices(Backend::Ndarray, Backend::Wgpu);
    compare(&probe(&config, &a), &probe(&config, &b), "ndarray vs wgpu");
}

#[test]
#[cfg_attr(nerf_no_wgpu, ignore = "no Vulkan driver for wgpu (apt-get install mesa-vulkan-drivers libvulkan1)")]
fn wgpu_and_ndarray_stay_close_over_20_adam_steps() {
    require_wgpu("wgpu_and_ndarray_stay_close_over_20_adam_steps");
    let config = preset();
    let (a, b) = devices(Backend::Ndarray, Backend::Wgpu);
    let (out_a, loss_a) = train(&config, &a, 20);
    let (out_b, loss_b) = train(&config, &b, 20);
    let d = max_abs_diff(&out_a, &out_b);
    eprintln!("after 20 Adam steps: output max |diff| {d:.3e}, loss {loss_a} vs {loss_b}");
    assert!(d < 0.05, "outputs drifted by {d}");
    assert!((loss_a - loss_b).abs() / loss_a < 0.05, "loss {loss_a} vs {loss_b}");
}
