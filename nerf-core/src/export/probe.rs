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
    /// Refuses an MPI: its planes hold colour and alpha per camera ray, not a density in space.
    pub fn new(model: &'a SceneModel, device: &Device, chunk: usize) -> Result<Self, ExportError> {
        if model.mpi().is_some() {
            return Err(ExportError::NoDensityField);
        }
        Ok(Self { model, device: device.clone(), chunk: chunk.max(1) })
    }
}

impl FieldProbe for ModelProbe<'_> {
    fn density(&self, points: &[f32]) -> Vec<f32> {
        let Some(ngp) = self.model.ngp() else {
            return self.model.density_at(points, &self.device).unwrap_or_default();
        };
        // Only the points in occupied cells go through the field.
        let occupied: Vec<bool> =
            points.chunks_exact(3).map(|p| ngp.grid.is_occupied(ngp.field_position([p[0], p[1], p[2]]))).collect();
        let kept: Vec<f32> =
            points.chunks_exact(3).zip(&occupied).filter(|(_, o)| **o).flat_map(|(p, _)| p.iter().copied()).collect();
        let mut sigma = ngp.density_at(&kept).into_iter();
        occupied.iter().map(|&o| if o { sigma.next().unwrap_or(0.0) } else { 0.0 }).collect()
    }

    fn render(&self, rays: &RayBatchCpu) -> RenderedRays {
        let mut black = rays.clone();
        black.background.iter_mut().for_each(|v| *v = 0.0);
        let n = rays.len();
        let r = render_batch(self.model, &black, n, 1, self.chunk, &self.device, &Appearance::Mean);
        RenderedRays { rgb: r.rgb.pixels, opacity: r.opacity, depth: r.depth }
    }
}
