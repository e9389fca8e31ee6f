//! Point clouds from the training views: each picked pixel's ray is rendered, and where its
//! opacity is high the point at its expected depth `o + (Σwᵢtᵢ / Σwᵢ)·d` is kept with the
//! straight colour `Σwᵢcᵢ / Σwᵢ`: the surface every training view agrees on, as nerfstudio's
//! and instant-ngp's point-cloud exports make it. Pixels are visited in a seeded random order
//! over all frames until enough points are kept, so the cloud covers every view evenly.

use nerf_data::{Rng, SceneSplit};

use crate::export::probe::FieldProbe;

/// Rays per render call.
const CHUNK: usize = 1 << 14;

/// Points with colours (in the field's coordinates until mapped by `world`).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct PointCloud {
    pub points: Vec<[f32; 3]>,
    /// Linear RGB in `[0, 1]`.
    pub colors: Vec<[f32; 3]>,
    /// Pixels rendered to find them.
    pub rendered: usize,
}

/// How [`point_cloud`] samples.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointCloudOptions {
    /// Points to keep at most.
    pub count: usize,
    /// Keep a pixel's point where its opacity is at least this.
    pub min_opacity: f32,
    /// Seeds the pixel order.
    pub seed: u64,
}

/// Stream of the pixel order (see `Rng::new`).
pub const POINT_CLOUD_STREAM: u64 = 0x9c;

/// Up to `options.count` points from `split`'s pixels.
pub fn point_cloud(probe: &dyn FieldProbe, split: &SceneSplit, options: PointCloudOptions) -> PointCloud {
    let mut picks: Vec<(u32, u32)> = Vec::new();
    for (f, frame) in split.frames.iter().enumerate() {
        picks.extend((0..frame.image.len() as u32).map(|p| (f as u32, p)));
    }
    let mut rng = Rng::new(options.seed, POINT_CLOUD_STREAM);
    // Fisher–Yates, lazily: only the prefix that gets rendered is shuffled.
    let mut cloud = PointCloud::default();
    let mut next = 0;
    while cloud.points.len() < options.count && next < picks.len() {
        let end = (next + CHUNK).min(picks.len());
        for i in next..end {
            let j = i + rng.below(picks.len() - i);
            picks.swap(i, j);
        }
        let rays = split.pixel_rays(&picks[next..end], [0.0; 3]);
        let r = probe.render(&rays);
        cloud.rendered += end - next;
        for i in 0..rays.len() {
            let a = r.opacity[i];
            if !(a >= options.min_opacity && a > 0.0) || cloud.points.len() >= options.count {
                continue;
            }
            let t = r.depth[i] / a;
            cloud.points.push([0, 1, 2].map(|k| rays.origins[i * 3 + k] + t * rays.directions[i * 3 + k]));
            cloud.colors.push([0, 1, 2].map(|k| (r.rgb[i * 3 + k] / a).clamp(0.0, 1.0)));
        }
        next = end;
    }
    cloud
}
