//! What an export asks of a radiance field: densities at points, and renders of rays. A trained
//! [`SceneModel`] answers through [`ModelProbe`]; the procedural scene answers exactly (see
//! `analytic_probe`), which is the tests' oracle.

use burn::prelude::*;
use nerf_data::RayBatchCpu;

use crate::eval::frame_render::render_batch;
use crate::export::error::ExportError;
use crate::models::nerfw::appearance::Appearance;
use crate::models::scene_model::SceneModel;

/// Rays rendered on black, in the field's coordinates.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RenderedRays {
    /// `[n, 3]` colour composited on black (premultiplied by the opacity).
    pub rgb: Vec<f32>,
    /// `[n]` accumulated opacity `Σ wᵢ`.
    pub opacity: Vec<f32>,
    /// `[n]` `Σ wᵢtᵢ` (divide by the opacity for the expected ray parameter).
    pub depth: Vec<f32>,
}

/// A field an export can mesh and sample.
pub trait FieldProbe {
    /// Densities σ at `points` `[n · 3]`.
    fn density(&self, points: &[f32]) -> Vec<f32>;
    /// Renders `rays` on black (their `background` is ignored).
    fn render(&self, rays: &RayBatchCpu) -> RenderedRays;
}

/// A trained NeRF or ngp model as a [`FieldProbe`] (NeRF-W with the mean appearance, static
/// field only). Densities come from the field that renders (NeRF's fine field where it has
/// one), and for ngp they are 0 where its occupancy grid is empty: its renderer never samples
/// there, so whatever the hash grid holds in those cells was never trained and never shows
/// (the floaters it would otherwise mesh). Renders are deterministic.
pub struct ModelProbe<'a> {
    model: &'a SceneModel,
    device: Device,
    chunk: usize,
}

impl<'a> ModelProbe<'a> {
    /// Refuses a model with no density in space (an MPI: its planes hold colour and alpha
    /// per camera ray).
    pub fn new(model: &'a SceneModel, device: &Device, chunk: usize) -> Result<Self, ExportError> {
        if model.density_at(&[], device).is_none() {
            return Err(ExportError::NoDensityField);
        }
        Ok(Self { model, device: device.clone(), chunk: chunk.max(1) })
    }
}

impl FieldProbe for ModelProbe<'_> {
    /// The method's [`export_density`](crate::models::SceneMethod::export_density).
    fn density(&self, points: &[f32]) -> Vec<f32> {
        self.model.export_density(points, &self.device).unwrap_or_default()
    }

    fn render(&self, rays: &RayBatchCpu) -> RenderedRays {
        let mut black = rays.clone();
        black.background.iter_mut().for_each(|v| *v = 0.0);
        let n = rays.len();
        let r = render_batch(self.model, &black, n, 1, self.chunk, &self.device, &Appearance::Mean);
        RenderedRays { rgb: r.rgb.pixels, opacity: r.opacity, depth: r.depth }
    }
}
