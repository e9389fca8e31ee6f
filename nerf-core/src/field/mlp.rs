//! A fully connected field: `depth` hidden layers of `width` units.
//!
//! With `kernels = "fused"` (the default) each layer whose activation is ReLU or none is one
//! fused op (`kernels/dense.rs`: the product, the bias and the ReLU in one pass, one autodiff
//! node); other activations follow it as tensor ops. `"tensor"` runs Burn's `Linear` and the
//! activations as tensor ops: the oracle. The parameters are the same `Linear`s either way.

use burn::module::Param;
use burn::nn::Linear;
use burn::prelude::*;

use crate::field::activation::{Activation, OutputActivation};
use crate::kernels::{DenseActivation, Kernels, dense};
use nerf_data::Rng;

/// Configuration of [`Mlp`].
#[derive(Config, Debug)]
pub struct MlpConfig {
    pub input_dim: usize,
    pub output_dim: usize,
    /// Units per hidden layer.
    #[config(default = 256)]
    pub width: usize,
    /// Number of hidden layers (0 gives a single linear map).
    #[config(default = 4)]
    pub depth: usize,
    #[config(default = "Activation::Relu")]
    pub activation: Activation,
    #[config(default = "OutputActivation::Sigmoid")]
    pub output_activation: OutputActivation,
    /// Seed of the CPU generator for the weights (backend-independent).
    #[config(default = 0)]
    pub seed: u64,
    /// The layers' implementation: the fused dense op or Burn's `Linear` and activations.
    #[config(default = "Kernels::Fused")]
    pub kernels: Kernels,
}

impl MlpConfig {
    /// Builds the MLP. Weights and biases are drawn on the CPU from `seed`,
    /// `U(−1/√fan_in, 1/√fan_in)` (PyTorch's and Burn's default `Linear` init), so the same
    /// seed gives bit-identical weights on every backend.
    pub fn init(&self, device: &Device) -> Mlp {
        let mut rng = Rng::new(self.seed, 0x006d_6c70); // stream "mlp"
        let mut dims = vec![self.input_dim];
        dims.extend(std::iter::repeat_n(self.width, self.depth));
        dims.push(self.output_dim);
        let layers = dims.windows(2).map(|w| linear(w[0], w[1], &mut rng, device)).collect();
        Mlp { layers, activation: self.activation, output_activation: self.output_activation, kernels: self.kernels }
    }
}

fn linear(fan_in: usize, fan_out: usize, rng: &mut Rng, device: &Device) -> Linear {
    let bound = 1.0 / (fan_in as f64).sqrt();
    let mut draw = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.uniform_in(-bound, bound) as f32).collect() };
    let w = draw(fan_in * fan_out);
    let b = draw(fan_out);
    Linear {
        weight: Param::from_tensor(Tensor::from_data(TensorData::new(w, [fan_in, fan_out]), device)),
        bias: Some(Param::from_tensor(Tensor::from_data(TensorData::new(b, [fan_out]), device))),
    }
}

/// `x → act(W₁x + b₁) → … → out_act(W_{depth+1} h + b)`.
#[derive(Module, Debug)]
pub struct Mlp {
    pub layers: Vec<Linear>,
    #[module(skip)]
    activation: Activation,
    #[module(skip)]
    output_activation: OutputActivation,
    #[module(skip)]
    kernels: Kernels,
}

impl Mlp {
    /// # Shapes
    /// - `x`: `[n, input_dim]` → `[n, output_dim]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let last = self.layers.len() - 1;
        let mut h = x;
        for (i, layer) in self.layers.iter().enumerate() {
            h = if i < last {
                self.layer(layer, h, self.activation == Activation::Relu, |t| self.activation.apply(t))
            } else {
                let out = self.output_activation;
                self.layer(layer, h, out == OutputActivation::Relu, |t| out.apply(t))
            };
        }
        h
    }

    /// `act(layer(h))`: the fused op with the activation inside it where that is a ReLU
    /// (`relu`), the fused op then `act` otherwise, or Burn's `Linear` then `act`.
    fn layer(&self, layer: &Linear, h: Tensor<2>, relu: bool, act: impl FnOnce(Tensor<2>) -> Tensor<2>) -> Tensor<2> {
        match self.fused(layer) {
            Some(bias) if relu => dense(h, layer.weight.val(), bias, DenseActivation::Relu),
            Some(bias) => act(dense(h, layer.weight.val(), bias, DenseActivation::None)),
            None => act(layer.forward(h)),
        }
    }

    /// The layer's bias when it runs as the fused op.
    fn fused(&self, layer: &Linear) -> Option<Tensor<1>> {
        (self.kernels == Kernels::Fused).then(|| layer.bias.as_ref().map(Param::val)).flatten()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_params_and_seeded_init() {
        let device = Device::flex();
        let cfg = MlpConfig::new(2, 3).with_width(8).with_depth(2).with_seed(5);
        let mlp = cfg.init(&device);
        assert_eq!(mlp.layers.len(), 3);
        assert_eq!(mlp.num_params(), (2 * 8 + 8) + (8 * 8 + 8) + (8 * 3 + 3));
        // A non-zero input, so the first layer's weights count too.
        let x =
            Tensor::<2>::from_data(TensorData::new(vec![0.3f32, -0.7, 1.1, 0.2, -0.4, 0.9, 0.0, 1.5], [4, 2]), &device);
        let y = mlp.forward(x.clone());
        assert_eq!(y.dims(), [4, 3]);
        let out = |m: &Mlp| m.forward(x.clone()).into_data().try_to_vec::<f32>().expect("f32");
        let y = y.into_data().try_to_vec::<f32>().expect("f32");
        // The same seed gives the same network, bit for bit; another seed another network, and
        // the outputs differ from row to row (the input reaches them).
        assert_eq!(y, out(&cfg.init(&device)));
        assert_ne!(y, out(&cfg.clone().with_seed(6).init(&device)));
        assert!(y[..3] != y[3..6] && y[3..6] != y[6..9], "{y:?}");
        // Only the first layer differs between these two: its weights must matter.
        let mut other = cfg.with_seed(6).init(&device);
        other.layers[1..].clone_from_slice(&mlp.layers[1..]);
        assert_ne!(y, out(&other));
    }

    #[test]
    fn depth_zero_is_affine() {
        let device = Device::flex();
        let mlp = MlpConfig::new(1, 1).with_depth(0).with_output_activation(OutputActivation::None).init(&device);
        let f = |v: f32| {
            let x = Tensor::<2>::from_data(TensorData::new(vec![v], [1, 1]), &device);
            mlp.forward(x).into_scalar::<f32>()
        };
        // Affine: f(2) - f(1) == f(1) - f(0).
        assert!(((f(2.0) - f(1.0)) - (f(1.0) - f(0.0))).abs() < 1e-6);
    }
}
