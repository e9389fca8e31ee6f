//! Input encodings: identity, frequency (positional) encoding, Gaussian random Fourier features.

mod any_encoding;
mod frequency_encoding;
mod gaussian_encoding;
mod identity_encoding;

pub use any_encoding::{Encoding, EncodingConfig};
pub use frequency_encoding::{FrequencyEncoding, FrequencyEncodingConfig};
pub use gaussian_encoding::{GaussianEncoding, GaussianEncodingConfig};
pub use identity_encoding::{IdentityEncoding, IdentityEncodingConfig};
