//! Input encodings: identity, frequency (positional) encoding, Gaussian random Fourier features,
//! the multiresolution hash encoding, spherical harmonics of directions; `SpatialEncoding`, the
//! one enum of the 3-D position encodings a scene field holds.

mod any_encoding;
mod frequency_encoding;
mod gaussian_encoding;
mod hash_encoding;
mod identity_encoding;
mod spatial_encoding;
mod spherical_harmonics;

pub use any_encoding::{Encoding, EncodingConfig};
pub use frequency_encoding::{FrequencyEncoding, FrequencyEncodingConfig, frequency_width};
pub use gaussian_encoding::{GaussianEncoding, GaussianEncodingConfig, gaussian_width};
pub use hash_encoding::{HashEncoding, HashEncodingConfig, HashGeometry, HashLevel, HashLookup};
pub use identity_encoding::{IdentityEncoding, IdentityEncodingConfig};
pub use spatial_encoding::{
    BoxFrequencyConfig, BoxFrequencyEncoding, SpatialEncoding, SpatialEncodingConfig, SpatialPoints,
};
pub use spherical_harmonics::{SH_COEFFICIENTS, spherical_harmonics, spherical_harmonics_rows};
