//! NeRF in the Wild (Martin-Brualla et al. 2021) on the ngp model: per-image appearance
//! latents, the transient head, their composite and what a render of them returns.

pub mod appearance;
pub mod composite;
pub mod field_config;
pub mod latent_table;
pub mod transient_head;
pub mod transient_render;

pub use appearance::Appearance;
pub use composite::{NerfwRender, TransientSamples, render_packed_nerfw};
pub use field_config::NerfwFieldConfig;
pub use latent_table::{LATENT_INIT_STD, LatentTable};
pub use transient_head::{TRANSIENT_DENSITY_SHIFT, TransientHead};
pub use transient_render::TransientRender;
