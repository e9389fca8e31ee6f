//! `[model]`: which model a run fits, and the coordinate MLP's own keys.

use serde::{Deserialize, Serialize};

use crate::config::encoding::EncodingSection;
use crate::config::mpi::MpiSection;
use crate::config::nerf::NerfSection;
use crate::config::nerfw::NerfwSection;
use crate::config::ngp::NgpSection;
use crate::field::activation::{Activation, OutputActivation};
use crate::kernels::Kernels;

/// Which model `nerf-cli fit` trains.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// A coordinate MLP (encoding + MLP), e.g. for the 2D image fit.
    #[default]
    Mlp,
    /// NeRF: coarse + fine fields, stratified and importance sampling, volume rendering
    /// (`[model.nerf]`).
    Nerf,
    /// instant-ngp: a multiresolution hash encoding with tiny MLPs, an occupancy grid and ray
    /// marching with empty-space skipping and early termination (`[model.ngp]`).
    Ngp,
    /// A multiplane image (Stereo Magnification): RGBA planes at fixed depths in a reference
    /// camera, warped by homographies and over-composited (`[model.mpi]`).
    Mpi,
}

nerf_data::display_as_config_name!(ModelKind);

impl ModelKind {
    /// Whether this model is fitted to a posed scene (NeRF, NGP, MPI) rather than an image.
    pub fn is_scene(self) -> bool {
        matches!(self, Self::Nerf | Self::Ngp | Self::Mpi)
    }
}

/// `[model]`
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ModelSection {
    pub kind: ModelKind,
    /// Units per hidden layer.
    pub width: usize,
    /// Hidden layers.
    pub depth: usize,
    pub activation: Activation,
    pub output_activation: OutputActivation,
    pub encoding: EncodingSection,
    /// The implementation of a scene method's ops that have a fused one (NeRF's positional
    /// encoding; ngp's hash encoding, composite and ray marcher; both methods' dense layers and
    /// Adam step): `"fused"` (backend-extension ops with hand-written backwards, `kernels/`) or
    /// `"tensor"` (Burn tensor ops, Burn's `Linear` and `Adam`: the oracle). One key for every
    /// method (`model.nerf.kernels` and `model.ngp.kernels` are read as it, with a warning).
    pub kernels: Kernels,
    pub nerf: NerfSection,
    pub ngp: NgpSection,
    /// `[model.nerfw]`; `[model.wild]` is read as this (deprecated spelling, with a warning).
    #[serde(alias = "wild")]
    pub nerfw: NerfwSection,
    pub mpi: MpiSection,
}

impl Default for ModelSection {
    fn default() -> Self {
        Self {
            kind: ModelKind::Mlp,
            width: 128,
            depth: 3,
            activation: Activation::Relu,
            output_activation: OutputActivation::Sigmoid,
            encoding: EncodingSection::default(),
            kernels: Kernels::Fused,
            nerf: NerfSection::default(),
            ngp: NgpSection::default(),
            nerfw: NerfwSection::default(),
            mpi: MpiSection::default(),
        }
    }
}
