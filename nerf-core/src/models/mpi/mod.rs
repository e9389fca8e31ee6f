//! Multiplane images (Stereo Magnification, Zhou et al. 2018): the plane geometry and its
//! homographies, the RGBA planes, over and volume compositing, the fitted model, and the
//! plane-sweep volume and network of the feed-forward variant.

pub mod compositor;
pub mod geometry;
pub mod method;
pub mod model;
pub mod plane_sweep;
pub mod planes;
pub mod stereo_net;

pub use compositor::{Compositing, MIN_TRANSMITTANCE, over_composite, volume_composite};
pub use geometry::{MpiGeometry, MpiNdc, PlaneSamples, apply_homography, plane_depths};
pub use model::{MpiModel, MpiModelConfig, MpiOutput};
pub use plane_sweep::plane_sweep_volume;
pub use planes::{Mpi, MpiSamples, logit, sample_planes};
pub use stereo_net::{MpiNet, MpiNetConfig};
