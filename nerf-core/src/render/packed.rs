//! Rendering **packed** samples: each ray's samples one after another (`ray_start[r]..
//! ray_start[r+1]`, any number per ray, zero included), as the ray marcher produces them.

use burn::prelude::*;

use crate::ops::chunked_select::select_rows;
use crate::render::volume::{RenderOutput, composite, compositing_weights};

/// Packed samples scattered into a padded `[rays, width]` layout: `map[r·width + j]` is the
/// packed index of ray `r`'s `j`-th sample, or `samples` (a zero row appended to the values)
/// for padding, whose `t` and `δ` are 0.
pub(crate) struct PaddedLayout {
    pub rays: usize,
    pub width: usize,
    map: Vec<i32>,
    pub t: Tensor<2>,
    pub delta: Tensor<2>,
}

impl PaddedLayout {
    pub fn new(ray_start: &[usize], t: &[f32], delta: &[f32], device: &Device) -> Self {
        let rays = ray_start.len().saturating_sub(1);
        let m = t.len();
        let width = ray_start.windows(2).map(|w| w[1] - w[0]).max().unwrap_or(0).max(1);
        let mut map = vec![m as i32; rays * width];
        let (mut t_pad, mut d_pad) = (vec![0f32; rays * width], vec![0f32; rays * width]);
        for r in 0..rays {
            for (j, i) in (ray_start[r]..ray_start[r + 1]).enumerate() {
                map[r * width + j] = i as i32;
                t_pad[r * width + j] = t[i];
                d_pad[r * width + j] = delta[i];
            }
        }
        let t = Tensor::<2>::from_data(TensorData::new(t_pad, [rays, width]), device);
        let delta = Tensor::<2>::from_data(TensorData::new(d_pad, [rays, width]), device);
        Self { rays, width, map, t, delta }
    }

    /// Host values per sample (`[samples]`, as `t` and `delta` were) → `[rays, width]`
    /// (padding 0), laid out by this layout's map.
    pub fn pad_host(&self, values: &[f32], device: &Device) -> Tensor<2> {
        let padded: Vec<f32> = self.map.iter().map(|&i| values.get(i as usize).copied().unwrap_or(0.0)).collect();
        Tensor::<2>::from_data(TensorData::new(padded, [self.rays, self.width]), device)
    }

    /// `[samples]` → `[rays, width]` (padding 0).
    pub fn scalar(&self, v: Tensor<1>) -> Tensor<2> {
        let ext = Tensor::cat(vec![v.clone(), Tensor::zeros([1], &v.device())], 0);
        select_rows(ext, &self.map).reshape([self.rays, self.width])
    }

    /// `[samples, 3]` → `[rays, width, 3]` (padding 0).
    pub fn color(&self, v: Tensor<2>) -> Tensor<3> {
        let ext = Tensor::cat(vec![v.clone(), Tensor::zeros([1, 3], &v.device())], 0);
        select_rows(ext, &self.map).reshape([self.rays, self.width, 3])
    }
}

/// Renders **packed** samples (a ray's samples one after another, `ray_start[r]..ray_start[r+1]`,
/// any number per ray, zero included), as the ray marcher produces them.
///
/// The packed values are scattered into a padded `[rays, max_per_ray]` layout by one `select`
/// from the values with a zero row appended: padding slots point at that row and get
/// `σ = 0, δ = 0`, so they have `α = 0` and change neither transmittance nor colour. Gradients
/// flow back through the `select` (a scatter-add, chunked: see `chunked_select`) to the packed
/// values.
///
/// # Shapes
/// - `sigma`: `[samples]`, `rgb`: `[samples, 3]`
/// - `ray_start`: `rays + 1` offsets; `t`, `delta`: `[samples]` (δ in world units)
/// - `background`: `[rays, 3]`
pub fn render_packed(
    sigma: Tensor<1>,
    rgb: Tensor<2>,
    ray_start: &[usize],
    t: &[f32],
    delta: &[f32],
    background: Tensor<2>,
) -> RenderOutput {
    let layout = PaddedLayout::new(ray_start, t, delta, &background.device());
    let weights = compositing_weights(layout.scalar(sigma), layout.delta.clone());
    composite(weights, layout.color(rgb), layout.t, background)
}
