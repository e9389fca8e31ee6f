//! Activation functions named in configs, and what a field returns per sample.

use burn::prelude::*;
use burn::tensor::activation;
use serde::{Deserialize, Serialize};

/// Hidden-layer activation.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Activation {
    #[default]
    Relu,
    Gelu,
    Silu,
    Tanh,
    /// `softplus(x) = ln(1 + eˣ)`, β = 1.
    Softplus,
}

impl Activation {
    /// Applies the activation elementwise.
    pub fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Self::Relu => activation::relu(x),
            Self::Gelu => activation::gelu(x),
            Self::Silu => activation::silu(x),
            Self::Tanh => activation::tanh(x),
            Self::Softplus => activation::softplus(x, 1.0),
        }
    }
}

/// Output activation of a field head.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum OutputActivation {
    /// Identity.
    None,
    /// `1 / (1 + e⁻ˣ)`: colours in `(0, 1)`.
    #[default]
    Sigmoid,
    Relu,
    Softplus,
}

impl OutputActivation {
    /// Applies the activation elementwise.
    pub fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Self::None => x,
            Self::Sigmoid => activation::sigmoid(x),
            Self::Relu => activation::relu(x),
            Self::Softplus => activation::softplus(x, 1.0),
        }
    }
}

/// The activation turning raw density into `σ ≥ 0`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum DensityActivation {
    /// `max(0, x)`: the NeRF paper's.
    #[default]
    Relu,
    /// `ln(1 + eˣ)`: never has zero gradient (mip-NeRF's choice, with a shift of −1).
    Softplus,
    /// `eˣ` forward with the gradient of `exp(min(x, 15))` (instant-ngp's truncated exponential).
    TruncExp,
}

impl DensityActivation {
    /// Applies the activation.
    pub fn apply<const D: usize>(self, x: Tensor<D>) -> Tensor<D> {
        match self {
            Self::Relu => burn::tensor::activation::relu(x),
            Self::Softplus => burn::tensor::activation::softplus(x, 1.0),
            Self::TruncExp => {
                // g has derivative exp(min(x, 15)); the forward value is corrected to exp(x)
                // by a detached offset.
                let c = x.clone().clamp_max(15.0);
                let g = c.clone().exp() + c.clone().exp().detach() * (x.clone() - c);
                (x.exp() - g.clone()).detach() + g
            }
        }
    }
}

/// Per-sample outputs of a radiance field (NeRF, instant-ngp).
#[derive(Debug, Clone)]
pub struct FieldOutput {
    /// `[n]` densities σ ≥ 0.
    pub sigma: Tensor<1>,
    /// `[n, 3]` colours in (0, 1).
    pub rgb: Tensor<2>,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trunc_exp_value_and_gradient() {
        let device = Device::flex().autodiff();
        let x = Tensor::<1>::from_data(TensorData::new(vec![0.5f32, 20.0], [2]), &device).require_grad();
        let y = DensityActivation::TruncExp.apply(x.clone());
        let v: Vec<f32> = y.clone().into_data().convert::<f32>().iter::<f32>().collect();
        assert!((v[0] - 0.5f32.exp()).abs() < 1e-5 && (v[1] / 20f32.exp() - 1.0).abs() < 1e-5, "{v:?}");
        let g = y.sum().backward();
        let gx: Vec<f32> = x.grad(&g).expect("grad").into_data().convert::<f32>().iter::<f32>().collect();
        assert!((gx[0] - 0.5f32.exp()).abs() < 1e-4, "{gx:?}");
        assert!((gx[1] / 15f32.exp() - 1.0).abs() < 1e-4, "{gx:?}");
    }
}
