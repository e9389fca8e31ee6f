//! The NeRF system's core, written once against Burn's runtime
//! [`Device`](burn::prelude::Device) so the same code runs on every backend. Only `nerf-cli`
//! names a backend.
//!
//! | module | what |
//! |---|---|
//! | [`config`] | the TOML schema (one file per table), its loader and its checks |
//! | [`encoding`] | identity, frequency, Gaussian Fourier, multiresolution hash, spherical harmonics |
//! | [`field`] | the MLP, activations and [`field::FieldOutput`], the coordinate field |
//! | [`render`] | ray batches, samplers, volume rendering (padded and packed), losses |
//! | [`models`] | scene methods behind [`models::SceneMethod`]: NeRF, instant-ngp, NeRF-W, MPIs |
//! | [`train`] | step reports, schedules, the image, scene and stereo trainers |
//! | [`eval`] | metrics, frame rendering and scoring, the test-time appearance fit |
//! | [`export`] | meshes and point clouds from a trained field, PLY and OBJ |
//! | [`ops`] | tensor operations Burn lacks as needed (chunked `select`) |
//! | [`kernels`] | fused ops with hand-written backwards: hash encoding, composite, ray march, PE, dense, Adam |

pub mod config;
pub mod encoding;
pub mod eval;
pub mod export;
pub mod field;
pub mod kernels;
pub mod models;
pub mod ops;
pub mod render;
pub mod train;
