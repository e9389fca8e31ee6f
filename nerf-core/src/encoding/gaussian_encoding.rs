use burn::module::Param;
use burn::prelude::*;

use nerf_data::Rng;

/// Configuration of [`GaussianEncoding`].
#[derive(Config, Debug)]
pub struct GaussianEncodingConfig {
    /// Input dimension `d`.
    pub input_dim: usize,
    /// Number of random frequencies `m` (output has `2m` Fourier features).
    pub num_features: usize,
    /// Standard deviation σ of the entries of `B`.
    pub scale: f64,
    /// Seed of the CPU generator drawing `B` (backend-independent).
    #[config(default = 0)]
    pub seed: u64,
    /// Whether the raw input `v` is prepended.
    #[config(default = false)]
    pub include_input: bool,
}

impl GaussianEncodingConfig {
    /// Draws `B ~ N(0, σ²)^{d×m}` on the CPU from `seed` and builds the encoding.
    pub fn init(&self, device: &Device) -> GaussianEncoding {
        let mut rng = Rng::new(self.seed, 0x6761_7573_7369_616e); // stream "gaussian"
        let b: Vec<f32> = (0..self.input_dim * self.num_features).map(|_| (rng.normal() * self.scale) as f32).collect();
        let b = Tensor::<2>::from_data(TensorData::new(b, [self.input_dim, self.num_features]), device);
        GaussianEncoding {
            b: Param::from_tensor(b).set_require_grad(false),
            input_dim: self.input_dim,
            num_features: self.num_features,
            include_input: self.include_input,
        }
    }
}

/// Gaussian random Fourier features (Tancik et al., NeurIPS 2020):
///
/// γ(v) = [cos(2π Bᵀv), sin(2π Bᵀv)],  B ∈ ℝ^{d×m}, B_ij ~ N(0, σ²)
///
/// `B` is fixed (not trained) but stored as a parameter so checkpoints carry it; with
/// `include_input` the raw `v` is prepended. Output dimension `2m (+ d)`.
#[derive(Module, Debug)]
pub struct GaussianEncoding {
    /// `[d, m]` frequency matrix (no gradient).
    pub b: Param<Tensor<2>>,
    input_dim: usize,
    num_features: usize,
    include_input: bool,
}

/// The output width of the Gaussian Fourier features: a sine and a cosine per feature, plus
/// the input itself when it is included (shared by the module, its config and the memory
/// estimate).
pub fn gaussian_width(input_dim: usize, num_features: usize, include_input: bool) -> usize {
    2 * num_features + if include_input { input_dim } else { 0 }
}

impl GaussianEncoding {
    /// Output dimension.
    pub fn output_dim(&self) -> usize {
        gaussian_width(self.input_dim, self.num_features, self.include_input)
    }

    /// # Shapes
    /// - `x`: `[n, d]` → `[n, output_dim]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let proj = x.clone().matmul(self.b.val()) * std::f64::consts::TAU; // [n, m]
        let feats = Tensor::cat(vec![proj.clone().cos(), proj.sin()], 1); // [n, 2m]
        if self.include_input { Tensor::cat(vec![x, feats], 1) } else { feats }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_documented_formula_and_is_seeded() {
        let device = Device::flex();
        let cfg = GaussianEncodingConfig::new(2, 4, 10.0).with_seed(3);
        let enc = cfg.init(&device);
        let b = enc.b.val().into_data().try_to_vec::<f32>().expect("f32");
        assert_eq!(b, cfg.init(&device).b.val().into_data().try_to_vec::<f32>().expect("f32"));
        let std = (b.iter().map(|v| v * v).sum::<f32>() / b.len() as f32).sqrt();
        assert!(std > 2.0 && std < 30.0, "B scale {std}");
        let v = [0.25f32, 0.6];
        let x = Tensor::<2>::from_data(TensorData::new(v.to_vec(), [1, 2]), &device);
        let got = enc.forward(x).into_data().try_to_vec::<f32>().expect("f32");
        for j in 0..4 {
            let z = std::f64::consts::TAU * (b[j] as f64 * 0.25 + b[4 + j] as f64 * 0.6);
            assert!((got[j] as f64 - z.cos()).abs() < 1e-4, "cos {j}");
            assert!((got[4 + j] as f64 - z.sin()).abs() < 1e-4, "sin {j}");
        }
    }
}
