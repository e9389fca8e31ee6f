use burn::prelude::*;

/// Configuration of [`IdentityEncoding`].
#[derive(Config, Debug)]
pub struct IdentityEncodingConfig {
    /// Input dimension `d`.
    pub input_dim: usize,
}

impl IdentityEncodingConfig {
    /// Builds the encoding (it has no parameters).
    pub fn init(&self, _device: &Device) -> IdentityEncoding {
        IdentityEncoding { input_dim: self.input_dim }
    }
}

/// γ(p) = p: the "naive" coordinate MLP input.
#[derive(Module, Debug)]
pub struct IdentityEncoding {
    input_dim: usize,
}

impl IdentityEncoding {
    /// Output dimension (`d`).
    pub fn output_dim(&self) -> usize {
        self.input_dim
    }

    /// # Shapes
    /// - `x`: `[n, d]` → `[n, d]`
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        x
    }
}
