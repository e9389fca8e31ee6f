//! The NeRF field (Mildenhall et al. 2020, fig. 7): density from position only, colour from a
//! position feature plus the encoded view direction.
//!
//! `γ(x) → [Linear(width) + ReLU] × depth` (with `γ(x)` concatenated back in after the layers
//! listed in `skips`) `→ σ_raw` (one unit, then the density activation) and `→ feature(width)`;
//! `[feature, γ_d(d/|d|)] → Linear(color_width) + ReLU → Linear(3) + sigmoid → rgb`.

use burn::prelude::*;

use crate::encoding::{FrequencyEncoding, FrequencyEncodingConfig};
use crate::field::activation::{Activation, DensityActivation, FieldOutput, OutputActivation};
use crate::field::mlp::{Mlp, MlpConfig};
use crate::kernels::Kernels;

/// Configuration of [`NerfField`].
#[derive(Config, Debug)]
pub struct NerfFieldConfig {
    /// Octaves of the position encoding (NeRF: 10).
    #[config(default = 10)]
    pub position_frequencies: usize,
    /// Octaves of the direction encoding (NeRF: 4).
    #[config(default = 4)]
    pub direction_frequencies: usize,
    /// Units of the trunk (NeRF: 256).
    #[config(default = 256)]
    pub width: usize,
    /// Trunk layers (NeRF: 8).
    #[config(default = 8)]
    pub depth: usize,
    /// Trunk layers (0-based) after whose output `γ(x)` is concatenated (NeRF: layer 4, i.e. `[4]`).
    #[config(default = "vec![4]")]
    pub skips: Vec<usize>,
    /// Units of the colour head (NeRF: 128).
    #[config(default = 128)]
    pub color_width: usize,
    #[config(default = "DensityActivation::Relu")]
    pub density_activation: DensityActivation,
    /// Seed of the CPU weight init.
    #[config(default = 0)]
    pub seed: u64,
    /// The positional encodings' and the MLP layers' implementation (fused ops or tensor ops).
    #[config(default = "Kernels::Fused")]
    pub kernels: Kernels,
}

impl NerfFieldConfig {
    /// Builds the field.
    pub fn init(&self, device: &Device) -> NerfField {
        let pos = FrequencyEncodingConfig::new(3, self.position_frequencies).with_kernels(self.kernels).init(device);
        let dir = FrequencyEncodingConfig::new(3, self.direction_frequencies).with_kernels(self.kernels).init(device);
        let pe = pos.output_dim();
        let mut trunk = Vec::with_capacity(self.depth);
        let mut input = pe;
        for i in 0..self.depth {
            trunk.push(self.dense(input, self.width, 100 + i as u64, OutputActivation::Relu, device));
            input = if self.skips.contains(&i) { self.width + pe } else { self.width };
        }
        NerfField {
            position_encoding: pos,
            direction_encoding: dir.clone(),
            trunk,
            density_head: self.dense(input, 1, 1, OutputActivation::None, device),
            feature_head: self.dense(input, self.width, 2, OutputActivation::None, device),
            color_head: MlpConfig::new(self.width + dir.output_dim(), 3)
                .with_width(self.color_width)
                .with_depth(1)
                .with_activation(Activation::Relu)
                .with_output_activation(OutputActivation::Sigmoid)
                .with_seed(self.seed.wrapping_add(3))
                .with_kernels(self.kernels)
                .init(device),
            skips: self.skips.clone(),
            density_activation: self.density_activation,
        }
    }

    fn dense(&self, fan_in: usize, fan_out: usize, stream: u64, act: OutputActivation, device: &Device) -> Mlp {
        MlpConfig::new(fan_in, fan_out)
            .with_depth(0)
            .with_output_activation(act)
            .with_seed(self.seed.wrapping_mul(1_000_003).wrapping_add(stream))
            .with_kernels(self.kernels)
            .init(device)
    }
}

/// The NeRF MLP.
#[derive(Module, Debug)]
pub struct NerfField {
    pub position_encoding: FrequencyEncoding,
    pub direction_encoding: FrequencyEncoding,
    pub trunk: Vec<Mlp>,
    pub density_head: Mlp,
    pub feature_head: Mlp,
    pub color_head: Mlp,
    skips: Vec<usize>,
    #[module(skip)]
    density_activation: DensityActivation,
}

impl NerfField {
    /// Density only (for occupancy queries and tests).
    ///
    /// # Shapes
    /// - `positions`: `[n, 3]` → `[n]`
    pub fn density(&self, positions: Tensor<2>) -> Tensor<1> {
        let (raw, _) = self.trunk_forward(positions);
        let [n, _] = raw.dims();
        self.density_activation.apply(raw.reshape([n]))
    }

    fn trunk_forward(&self, positions: Tensor<2>) -> (Tensor<2>, Tensor<2>) {
        let encoded = self.position_encoding.forward(positions); // [n, pe]
        let mut h = encoded.clone();
        for (i, layer) in self.trunk.iter().enumerate() {
            h = layer.forward(h);
            if self.skips.contains(&i) {
                h = Tensor::cat(vec![h, encoded.clone()], 1);
            }
        }
        (self.density_head.forward(h.clone()), h)
    }

    /// # Shapes
    /// - `positions`: `[n, 3]`
    /// - `directions`: `[n, 3]`, unit length
    /// - `density_noise`: optional `[n, 1]` added to the raw density (NeRF's `raw_noise_std`)
    pub fn forward(
        &self,
        positions: Tensor<2>,
        directions: Tensor<2>,
        density_noise: Option<Tensor<2>>,
    ) -> FieldOutput {
        let (raw, h) = self.trunk_forward(positions);
        let raw = match density_noise {
            Some(noise) => raw + noise,
            None => raw,
        };
        let [n, _] = raw.dims();
        let sigma = self.density_activation.apply(raw.reshape([n]));
        let feature = self.feature_head.forward(h); // [n, width]
        let d = self.direction_encoding.forward(directions); // [n, de]
        let rgb = self.color_head.forward(Tensor::cat(vec![feature, d], 1)); // [n, 3]
        FieldOutput { sigma, rgb }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shapes_and_the_paper_sized_parameter_count() {
        let device = Device::flex();
        let field = NerfFieldConfig::new().init(&device);
        // NeRF: 63-d position encoding, 27-d direction encoding, 8×256 trunk with a skip.
        let pe = 63;
        let want = (pe * 256 + 256) + 3 * (256 * 256 + 256) + (256 * 256 + 256) // layers 0..=4 (skip after 4)
            + ((256 + pe) * 256 + 256) + 2 * (256 * 256 + 256) // layers 5..=7
            + (256 + 1) + (256 * 256 + 256) // density and feature heads
            + ((256 + 27) * 128 + 128) + (128 * 3 + 3); // colour head
        assert_eq!(field.num_params(), want);
        let x = Tensor::<2>::zeros([5, 3], &device);
        let out = field.forward(x.clone(), x, None);
        assert_eq!(out.sigma.dims(), [5]);
        assert_eq!(out.rgb.dims(), [5, 3]);
    }

    #[test]
    fn density_ignores_the_view_direction() {
        let device = Device::flex();
        let field = NerfFieldConfig::new().with_width(32).with_depth(3).with_skips(vec![1]).init(&device);
        let x = Tensor::<2>::from_data(TensorData::new(vec![0.1f32, 0.2, 0.3, -0.5, 0.4, 0.0], [2, 3]), &device);
        let d1 = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 0.0, 1.0, 1.0, 0.0, 0.0], [2, 3]), &device);
        let d2 = Tensor::<2>::from_data(TensorData::new(vec![0.0f32, 1.0, 0.0, 0.0, 0.0, -1.0], [2, 3]), &device);
        let a = field.forward(x.clone(), d1, None);
        let b = field.forward(x.clone(), d2, None);
        let s = |t: Tensor<1>| t.into_data().convert::<f32>().iter::<f32>().collect::<Vec<f32>>();
        assert_eq!(s(a.sigma), s(b.sigma));
        assert_eq!(
            s(field.density(x)),
            s(field
                .forward(
                    Tensor::<2>::from_data(TensorData::new(vec![0.1f32, 0.2, 0.3, -0.5, 0.4, 0.0], [2, 3]), &device),
                    Tensor::<2>::zeros([2, 3], &device),
                    None
                )
                .sigma)
        );
        assert_ne!(
            a.rgb.into_data().convert::<f32>().iter::<f32>().collect::<Vec<f32>>(),
            b.rgb.into_data().convert::<f32>().iter::<f32>().collect::<Vec<f32>>()
        );
    }
}
