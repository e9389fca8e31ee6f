//! Rendering whole frames (or any CPU ray batch) from a scene model, in chunks, without
//! gradients: RGB, depth, opacity and NeRF-W's layers.

use burn::prelude::*;
use nerf_data::{ImageData, RayBatchCpu, SceneSplit};

use crate::models::forward_options::ForwardOptions;
use crate::models::nerfw::appearance::Appearance;
use crate::models::scene_model::SceneModel;

/// A rendered image with its depth and opacity maps.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameRender {
    pub rgb: ImageData,
    /// `[height · width]` expected ray parameter.
    pub depth: Vec<f32>,
    /// `[height · width]` accumulated opacity.
    pub opacity: Vec<f32>,
    /// NeRF-W renders of a training image: the static and the transient field alone.
    pub layers: Option<FrameLayers>,
}

/// The two fields of a NeRF-W render, each composited alone on the background.
#[derive(Debug, Clone, PartialEq)]
pub struct FrameLayers {
    pub static_rgb: ImageData,
    pub transient_rgb: ImageData,
}

/// Renders a CPU ray batch with `model` (no gradients) in chunks of `chunk` rays, with the
/// latents `appearance` picks. A chunk whose samples exceed the model's
/// [`render_sample_budget`](SceneModel::render_sample_budget) is rendered in several calls
/// (each stops after the ray that reaches the budget), so memory stays bounded early in
/// training too, when instant-ngp's occupancy grid still marches every cell.
pub fn render_batch(
    model: &SceneModel,
    rays: &RayBatchCpu,
    width: usize,
    height: usize,
    chunk: usize,
    device: &Device,
    appearance: &Appearance,
) -> FrameRender {
    let model = model.valid();
    let appearance = match appearance {
        Appearance::Latent(z) => Appearance::Latent(Tensor::from_data(z.clone().into_data(), device)),
        other => other.clone(),
    };
    let options = ForwardOptions { sample_budget: model.render_sample_budget(), ..ForwardOptions::render(appearance) };
    let n = rays.len();
    let (mut rgb, mut depth, mut opacity) = (Vec::with_capacity(n * 3), Vec::with_capacity(n), Vec::with_capacity(n));
    let (mut static_rgb, mut transient_rgb) = (Vec::new(), Vec::new());
    let values = |t: Tensor<2>| -> Vec<f32> { t.into_data().convert::<f32>().iter::<f32>().collect() };
    let colors = |t: Tensor<2>| -> Vec<f32> { values(t).into_iter().map(|v| v.clamp(0.0, 1.0)).collect() };
    let mut start = 0;
    while start < n {
        let len = chunk.max(1).min(n - start);
        let part = rays.slice(start, len);
        let out = model.forward(&part, device, &options, None);
        // The first `out.rays` of the chunk: all of them unless the sample budget stopped it,
        // and at least one (the marcher stops only before a ray, once the budget is reached).
        assert!(out.rays > 0 && out.rays <= len, "a render call rendered {} of {len} rays", out.rays);
        let len = out.rays;
        let best = &out.render;
        rgb.extend(colors(best.rgb.clone()));
        depth.extend(values(best.depth.clone().unsqueeze_dim::<2>(1)));
        opacity.extend(values(best.opacity.clone().unsqueeze_dim::<2>(1)));
        if let Some((s, t)) = out.transient.as_ref().and_then(|t| t.static_only.as_ref().zip(t.transient_only.as_ref()))
        {
            static_rgb.extend(colors(s.rgb.clone()));
            transient_rgb.extend(colors(t.rgb.clone()));
        }
        start += len;
    }
    let layers = (static_rgb.len() == n * 3 && n > 0).then(|| FrameLayers {
        static_rgb: ImageData::new(width, height, static_rgb),
        transient_rgb: ImageData::new(width, height, transient_rgb),
    });
    FrameRender { rgb: ImageData::new(width, height, rgb), depth, opacity, layers }
}

/// Renders frame `frame` of `split` on the split's background.
pub fn render_frame(
    model: &SceneModel,
    split: &SceneSplit,
    frame: usize,
    chunk: usize,
    device: &Device,
    appearance: &Appearance,
) -> FrameRender {
    let f = &split.frames[frame];
    let rays = split.image_rays(frame, 0, f.image.len());
    render_batch(model, &rays, f.image.width, f.image.height, chunk, device, appearance)
}
