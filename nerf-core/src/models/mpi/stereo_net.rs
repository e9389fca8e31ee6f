//! Stereo Magnification's network, small: a UNet that maps a reference image and the
//! plane-sweep volume of a second image to an MPI in the reference camera.
//!
//! Input `[1, 3 + 3D, H, W]` (the reference image, then slice `k` of the volume for each plane);
//! three levels of two 3×3 convolutions each (`c`, `2c`, `4c` channels; stride-2 convolutions
//! down, nearest-neighbour ×2 up, skip connections by concatenation), ReLU, then a 3×3
//! convolution to `2D + 3` channels. As in the paper the colours are not predicted directly:
//! plane `k` has colour `w_k·I_ref + (1 − w_k)·I_bg`, a per-pixel blend of the reference image
//! and one predicted background image, with `w_k = σ(·)`, `α_k = σ(·)` and `I_bg = σ(·)`.
//! `H` and `W` must be multiples of 4 (the caller pads).

use burn::module::Param;
use burn::nn::PaddingConfig2d;
use burn::nn::conv::{Conv2d, Conv2dConfig};
use burn::prelude::*;
use burn::tensor::activation::{relu, sigmoid};

use nerf_data::Rng;

/// Configuration of [`MpiNet`].
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MpiNetConfig {
    pub planes: usize,
    /// Channels of the first level `c`.
    pub width: usize,
    /// Weights are drawn on the CPU from it (the same network on every backend and run).
    pub seed: u64,
}

/// The UNet.
#[derive(Module, Debug)]
pub struct MpiNet {
    enc1: [Conv2d; 2],
    enc2: [Conv2d; 2],
    enc3: [Conv2d; 2],
    dec2: Conv2d,
    dec1: Conv2d,
    head: Conv2d,
    #[module(skip)]
    planes: usize,
}

/// A 3×3 convolution with weights and biases drawn from `rng`, `U(±1/√fan_in)` (Burn's default
/// Kaiming-uniform bound), `fan_in = 9·input`.
fn conv(input: usize, output: usize, stride: usize, rng: &mut Rng, device: &Device) -> Conv2d {
    let mut layer = Conv2dConfig::new([input, output], [3, 3])
        .with_stride([stride, stride])
        .with_padding(PaddingConfig2d::Explicit(1, 1, 1, 1))
        .init(device);
    let bound = 1.0 / ((9 * input) as f64).sqrt();
    let mut draw = |n: usize| -> Vec<f32> { (0..n).map(|_| rng.uniform_in(-bound, bound) as f32).collect() };
    layer.weight =
        Param::from_tensor(Tensor::from_data(TensorData::new(draw(output * input * 9), [output, input, 3, 3]), device));
    layer.bias = Some(Param::from_tensor(Tensor::from_data(TensorData::new(draw(output), [output]), device)));
    layer
}

impl MpiNetConfig {
    /// Builds the network, its weights drawn on the CPU from `seed`.
    pub fn init(&self, device: &Device) -> MpiNet {
        let (c, d) = (self.width.max(1), self.planes);
        let mut rng = Rng::new(self.seed, 0x756e_6574); // stream "unet"
        let r = &mut rng;
        MpiNet {
            enc1: [conv(3 + 3 * d, c, 1, r, device), conv(c, c, 1, r, device)],
            enc2: [conv(c, 2 * c, 2, r, device), conv(2 * c, 2 * c, 1, r, device)],
            enc3: [conv(2 * c, 4 * c, 2, r, device), conv(4 * c, 4 * c, 1, r, device)],
            dec2: conv(6 * c, 2 * c, 1, r, device),
            dec1: conv(3 * c, c, 1, r, device),
            head: conv(c, 2 * d + 3, 1, r, device),
            planes: d,
        }
    }
}

/// ×2 nearest-neighbour upsampling: `[n, c, h, w] → [n, c, 2h, 2w]`.
fn upsample(x: Tensor<4>) -> Tensor<4> {
    let [n, c, h, w] = x.dims();
    x.reshape([n, c, h, 1, w, 1]).repeat_dim(3, 2).repeat_dim(5, 2).reshape([n, c, 2 * h, 2 * w])
}

impl MpiNet {
    /// The predicted MPI as activated RGBA texels `[D·H·W, 4]` (plane `k`'s texel `(i, j)` at
    /// row `(k·H + i)·W + j`).
    ///
    /// # Shapes
    /// - `input`: `[1, 3 + 3D, H, W]`, its first three channels the reference image
    pub fn forward(&self, input: Tensor<4>) -> Tensor<2> {
        let [_, _, h, w] = input.dims();
        let d = self.planes;
        let reference = input.clone().narrow(1, 0, 3); // [1, 3, H, W]
        let two = |layers: &[Conv2d; 2], x: Tensor<4>| relu(layers[1].forward(relu(layers[0].forward(x))));
        let e1 = two(&self.enc1, input); // [1, c, H, W]
        let e2 = two(&self.enc2, e1.clone()); // [1, 2c, H/2, W/2]
        let e3 = two(&self.enc3, e2.clone()); // [1, 4c, H/4, W/4]
        let u2 = relu(self.dec2.forward(Tensor::cat(vec![upsample(e3), e2], 1))); // [1, 2c, H/2, W/2]
        let u1 = relu(self.dec1.forward(Tensor::cat(vec![upsample(u2), e1], 1))); // [1, c, H, W]
        let out = self.head.forward(u1); // [1, 2D + 3, H, W]
        let alpha = sigmoid(out.clone().narrow(1, 0, d)).reshape([d, 1, h, w]);
        let blend = sigmoid(out.clone().narrow(1, d, d)).reshape([d, 1, h, w]);
        let background = sigmoid(out.narrow(1, 2 * d, 3)); // [1, 3, H, W]
        let blend = blend.repeat_dim(1, 3); // [D, 3, H, W]
        // [D, 3, H, W]
        let color = blend.clone() * reference.repeat_dim(0, d) + (-blend + 1.0) * background.repeat_dim(0, d);
        Tensor::cat(vec![color, alpha], 1).permute([0, 2, 3, 1]).reshape([d * h * w, 4])
    }
}
