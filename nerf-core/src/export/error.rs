//! Why an export cannot be made.

/// An export that cannot be made, with what to change.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    #[error(
        "a multiplane image has no density field in space to mesh or sample (its planes hold \
         colour and alpha per reference-camera ray); export meshes and point clouds from NeRF and \
         ngp runs"
    )]
    NoDensityField,
    #[error("--resolution {0} is out of range: give 8 ..= 1024 cells along the scene box's longest side")]
    Resolution(usize),
    #[error("the mesh box {min:?} .. {max:?} is empty")]
    EmptyBox { min: [f32; 3], max: [f32; 3] },
    #[error(
        "threshold auto needs opaque training pixels, and none of the {tried} rendered reached \
         opacity {min_opacity}: the model sees no surface (train longer, or give --threshold)"
    )]
    NoOpaquePixels { tried: usize, min_opacity: f32 },
    #[error(
        "the density on the {cells} lattice spans {smallest} .. {largest}, so the threshold \
         {threshold} crosses no surface: give a --threshold inside that range"
    )]
    NoSurface { threshold: f32, smallest: f32, largest: f32, cells: String },
    #[error("cannot write the PLY file: {0}")]
    Ply(String),
}
