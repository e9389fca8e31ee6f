use burn::prelude::*;

use crate::kernels::{FrequencyLayout, Kernels, frequency_encode};

/// Configuration of [`FrequencyEncoding`].
#[derive(Config, Debug)]
pub struct FrequencyEncodingConfig {
    /// Input dimension `d`.
    pub input_dim: usize,
    /// Number of octaves `L`.
    pub num_frequencies: usize,
    /// Whether the raw input `p` is prepended.
    #[config(default = true)]
    pub include_input: bool,
    /// The fused op ([`crate::kernels::frequency_encode`]) or the tensor-op path (its oracle).
    #[config(default = "Kernels::Fused")]
    pub kernels: Kernels,
}

impl FrequencyEncodingConfig {
    /// Builds the encoding (it has no trainable parameters).
    pub fn init(&self, _device: &Device) -> FrequencyEncoding {
        FrequencyEncoding {
            input_dim: self.input_dim,
            num_frequencies: self.num_frequencies,
            include_input: self.include_input,
            kernels: self.kernels,
        }
    }
}

/// The NeRF positional encoding with `L` octaves of **π**:
///
/// γ(p) = [p, sin(2⁰πp), cos(2⁰πp), sin(2¹πp), cos(2¹πp), …, sin(2^{L−1}πp), cos(2^{L−1}πp)]
///
/// - frequencies are `2ᵏ·π` for `k = 0 … L−1` (the paper's formula; note the π);
/// - each `sin`/`cos` block covers all `d` input dimensions: per octave the layout is
///   `[sin(2ᵏπ p₁) … sin(2ᵏπ p_d), cos(2ᵏπ p₁) … cos(2ᵏπ p_d)]`;
/// - the raw `p` comes first when `include_input` is set;
/// - output dimension `d·(include_input as usize) + 2·L·d`.
///
/// Pinned by `nerf-core` unit tests against a direct evaluation of this formula. Two
/// implementations (`kernels`): one fused op (the default, [`crate::kernels::frequency_encode`])
/// and the chain of tensor ops below, its oracle; they agree to `f32` rounding.
#[derive(Module, Debug)]
pub struct FrequencyEncoding {
    input_dim: usize,
    num_frequencies: usize,
    include_input: bool,
    #[module(skip)]
    kernels: Kernels,
}

/// The output width of γ on `input_dim` inputs with `num_frequencies` octaves: a sine and a
/// cosine per octave and input, plus the input itself when it is included. The one formula
/// the module, its config and the memory estimate share.
pub fn frequency_width(input_dim: usize, num_frequencies: usize, include_input: bool) -> usize {
    let raw = if include_input { input_dim } else { 0 };
    raw + 2 * num_frequencies * input_dim
}

impl FrequencyEncoding {
    /// Output dimension.
    pub fn output_dim(&self) -> usize {
        frequency_width(self.input_dim, self.num_frequencies, self.include_input)
    }

    /// # Shapes
    /// - `x`: `[n, d]` → `[n, output_dim]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        let [n, d] = x.dims();
        let l = self.num_frequencies;
        if l == 0 {
            return x;
        }
        if self.kernels == Kernels::Fused {
            let layout = FrequencyLayout { octaves: l, include_input: self.include_input };
            return frequency_encode(x, layout);
        }
        let freqs: Vec<f32> = (0..l).map(|k| std::f32::consts::PI * 2f32.powi(k as i32)).collect();
        let freqs = Tensor::<3>::from_data(TensorData::new(freqs, [1, l, 1]), &x.device());
        let scaled = x.clone().unsqueeze_dim::<3>(1) * freqs; // [n, l, d]
        let encoded = Tensor::stack::<4>(vec![scaled.clone().sin(), scaled.cos()], 2) // [n, l, 2, d]
            .reshape([n, 2 * l * d]);
        if self.include_input { Tensor::cat(vec![x, encoded], 1) } else { encoded }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn matches_the_documented_formula() {
        for kernels in [Kernels::Fused, Kernels::Tensor] {
            let device = Device::flex();
            let enc = FrequencyEncodingConfig::new(2, 3).with_kernels(kernels).init(&device);
            assert_eq!(enc.output_dim(), 2 + 12);
            let p = [0.3f32, -0.7];
            let x = Tensor::<2>::from_data(TensorData::new(p.to_vec(), [1, 2]), &device);
            let got = enc.forward(x).into_data().try_to_vec::<f32>().expect("f32");
            let mut want = p.to_vec();
            for k in 0..3 {
                let f = std::f64::consts::PI * 2f64.powi(k);
                want.extend(p.iter().map(|&v| (f * v as f64).sin() as f32));
                want.extend(p.iter().map(|&v| (f * v as f64).cos() as f32));
            }
            assert_eq!(got.len(), want.len());
            for (g, w) in got.iter().zip(&want) {
                assert!((g - w).abs() < 1e-5, "{kernels}: got {got:?}\nwant {want:?}");
            }
            // The first octave is π, not 2π: sin(π·0.5) = 1.
            let half = Tensor::<2>::from_data(TensorData::new(vec![0.5f32], [1, 1]), &device);
            let e = FrequencyEncodingConfig::new(1, 1).with_include_input(false).with_kernels(kernels).init(&device);
            let v = e.forward(half).into_data().try_to_vec::<f32>().expect("f32");
            assert!((v[0] - 1.0).abs() < 1e-6 && v[1].abs() < 1e-6, "{kernels}: {v:?}");
        }
    }
}
