//! Ray batches from a scene split. Nothing per ray is stored: each batch picks pixels
//! (seeded), builds their rays from the frame's camera, and composites the pixel colours on
//! the background, so memory is the 8-bit images alone.

use crate::camera::{Camera, Rays, ndc_rays};
use crate::rng::Rng;
use crate::scene::{NdcSpace, SceneSplit};

/// A batch of rays with their target colours, row-major on the CPU.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct RayBatchCpu {
    /// `[n, 3]`
    pub origins: Vec<f32>,
    /// `[n, 3]` unnormalised (see `camera`)
    pub directions: Vec<f32>,
    /// `[n]`
    pub near: Vec<f32>,
    /// `[n]`
    pub far: Vec<f32>,
    /// `[n, 3]` pixel colours composited on `background`
    pub colors: Vec<f32>,
    /// `[n, 3]` the background each ray was composited on (the renderer must use the same)
    pub background: Vec<f32>,
    /// `[n]` the frame of its split each ray comes from (0 for a novel camera): training
    /// rays pick their image's appearance and transient latents by it (NeRF-W).
    pub image: Vec<u32>,
}

impl RayBatchCpu {
    /// Number of rays.
    pub fn len(&self) -> usize {
        self.near.len()
    }

    /// True for an empty batch.
    pub fn is_empty(&self) -> bool {
        self.near.is_empty()
    }

    /// Rays `start .. start + len` (clipped to the batch).
    pub fn slice(&self, start: usize, len: usize) -> Self {
        let end = (start + len).min(self.len());
        let start = start.min(end);
        Self {
            origins: self.origins[start * 3..end * 3].to_vec(),
            directions: self.directions[start * 3..end * 3].to_vec(),
            near: self.near[start..end].to_vec(),
            far: self.far[start..end].to_vec(),
            colors: self.colors[start * 3..end * 3].to_vec(),
            background: self.background[start * 3..end * 3].to_vec(),
            image: self.image[start..end].to_vec(),
        }
    }
}

/// How training batches are drawn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BatchOptions {
    /// Fraction of each image's height and width, centred, to draw from (1 = whole image).
    /// The NeRF code's `precrop_frac` for the first iterations on Blender scenes.
    pub crop_fraction: f32,
    /// Composite each ray on a uniformly random colour instead of the split's background.
    pub random_background: bool,
}

impl Default for BatchOptions {
    fn default() -> Self {
        Self { crop_fraction: 1.0, random_background: false }
    }
}

/// The ray through pixel `(row, col)` of `camera`, mapped to NDC when `ndc` is given.
fn pixel_ray(camera: &Camera, row: usize, col: usize, ndc: Option<&NdcSpace>) -> ([f32; 3], [f32; 3]) {
    let (o, d) = camera.pixel_ray(row, col);
    match ndc {
        Some(n) => {
            let r =
                ndc_rays(&Rays { origins: o.to_vec(), directions: d.to_vec() }, n.fx, n.fy, n.width, n.height, n.near);
            ([r.origins[0], r.origins[1], r.origins[2]], [r.directions[0], r.directions[1], r.directions[2]])
        }
        None => (o, d),
    }
}

/// Every pixel ray of a (novel) camera, row-major, with `near`/`far` and a fixed background;
/// `colors` is the background (there is no target).
pub fn camera_rays(camera: &Camera, near: f32, far: f32, ndc: Option<&NdcSpace>, background: [f32; 3]) -> RayBatchCpu {
    let pixels: Vec<usize> = (0..camera.width * camera.height).collect();
    camera_pixel_rays(camera, &pixels, near, far, ndc, background)
}

/// [`camera_rays`] for the pixels `pixels` only (row-major indices `row · width + col`), in
/// that order.
pub fn camera_pixel_rays(
    camera: &Camera,
    pixels: &[usize],
    near: f32,
    far: f32,
    ndc: Option<&NdcSpace>,
    background: [f32; 3],
) -> RayBatchCpu {
    let mut out = RayBatchCpu::default();
    for &p in pixels {
        let (o, d) = pixel_ray(camera, p / camera.width, p % camera.width, ndc);
        out.origins.extend_from_slice(&o);
        out.directions.extend_from_slice(&d);
        out.near.push(near);
        out.far.push(far);
        out.colors.extend_from_slice(&background);
        out.background.extend_from_slice(&background);
        out.image.push(0);
    }
    out
}

impl SceneSplit {
    fn push_ray(&self, out: &mut RayBatchCpu, frame: usize, pixel: usize, background: [f32; 3]) {
        let f = &self.frames[frame];
        let (o, d) = pixel_ray(&f.camera, pixel / f.image.width, pixel % f.image.width, self.ndc.as_ref());
        out.origins.extend_from_slice(&o);
        out.directions.extend_from_slice(&d);
        out.near.push(self.near);
        out.far.push(self.far);
        out.colors.extend_from_slice(&f.image.rgb(pixel, background));
        out.background.extend_from_slice(&background);
        out.image.push(frame as u32);
    }

    /// The rays of the pixels `picks` (`(frame, row-major pixel)` pairs), in that order,
    /// composited on `background`.
    pub fn pixel_rays(&self, picks: &[(u32, u32)], background: [f32; 3]) -> RayBatchCpu {
        let mut out = RayBatchCpu::default();
        for &(frame, pixel) in picks {
            self.push_ray(&mut out, frame as usize, pixel as usize, background);
        }
        out
    }

    /// `n` random rays across all frames (uniform over pixels of the crop), seeded by `rng`.
    pub fn sample_rays(&self, rng: &mut Rng, n: usize, options: BatchOptions) -> RayBatchCpu {
        let mut out = RayBatchCpu::default();
        if self.frames.is_empty() {
            return out;
        }
        let (w, h) = (self.frames[0].image.width, self.frames[0].image.height);
        let frac = options.crop_fraction.clamp(0.0, 1.0);
        let (cw, ch) =
            (((w as f32 * frac).round() as usize).clamp(1, w), ((h as f32 * frac).round() as usize).clamp(1, h));
        let (c0, r0) = ((w - cw) / 2, (h - ch) / 2);
        for _ in 0..n {
            let frame = rng.below(self.frames.len());
            let pixel = (r0 + rng.below(ch)) * w + c0 + rng.below(cw);
            let background = if options.random_background {
                [rng.uniform() as f32, rng.uniform() as f32, rng.uniform() as f32]
            } else {
                self.background
            };
            self.push_ray(&mut out, frame, pixel, background);
        }
        out
    }

    /// The rays of pixels `start .. start + len` of frame `frame` (row-major), on the split's
    /// background: evaluation renders an image chunk by chunk.
    pub fn image_rays(&self, frame: usize, start: usize, len: usize) -> RayBatchCpu {
        let mut out = RayBatchCpu::default();
        let total = self.frames[frame].image.len();
        for pixel in start..(start + len).min(total) {
            self.push_ray(&mut out, frame, pixel, self.background);
        }
        out
    }

    /// `n` random rays of frame `frame` whose pixel column lies in `columns`, on the split's
    /// background (NeRF-W's test-time latent is fitted on the left half of an image).
    pub fn sample_frame_rays(
        &self,
        rng: &mut Rng,
        frame: usize,
        n: usize,
        columns: std::ops::Range<usize>,
    ) -> RayBatchCpu {
        let mut out = RayBatchCpu::default();
        let (w, h) = (self.frames[frame].image.width, self.frames[frame].image.height);
        let (c0, c1) = (columns.start.min(w), columns.end.min(w));
        if c1 <= c0 {
            return out;
        }
        for _ in 0..n {
            let pixel = rng.below(h) * w + c0 + rng.below(c1 - c0);
            self.push_ray(&mut out, frame, pixel, self.background);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use crate::procedural::scene::ProceduralScene;
    use crate::ray_sampler::BatchOptions;
    use crate::rng::Rng;
    use crate::scene::Split;

    #[test]
    fn batches_are_seeded_cropped_and_consistent_with_the_image() {
        let split = ProceduralScene::default().split(Split::Train, 4, 16, [1.0; 3]);
        let a = split.sample_rays(&mut Rng::new(1, 0), 64, BatchOptions::default());
        let b = split.sample_rays(&mut Rng::new(1, 0), 64, BatchOptions::default());
        assert_eq!(a, b);
        assert_eq!(a.len(), 64);
        // Central crop of 0.5: every ray goes through the middle 8×8 pixels, whose centres are
        // within 3.5 px of the principal point on each axis; the camera-z component of a
        // direction is −1, so 1/|d| bounds the angle to the optical axis.
        let f = split.frames[0].camera.fx;
        let min_cos = 1.0 / (1.0 + 2.0 * (3.5 / f).powi(2)).sqrt();
        let cos_axis = |b: &crate::ray_sampler::RayBatchCpu, i: usize| {
            let d = &b.directions[i * 3..i * 3 + 3];
            1.0 / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
        };
        let crop = BatchOptions { crop_fraction: 0.5, random_background: false };
        let c = split.sample_rays(&mut Rng::new(2, 0), 200, crop);
        assert!((0..c.len()).all(|i| cos_axis(&c, i) >= min_cos - 1e-6), "a ray outside the crop");
        let full = split.sample_rays(&mut Rng::new(2, 0), 200, BatchOptions::default());
        assert!((0..full.len()).any(|i| cos_axis(&full, i) < min_cos - 1e-3), "uncropped rays should leave it");
        // Eval rays of frame 0 reproduce its composited pixels in order.
        let e = split.image_rays(0, 0, 16 * 16);
        let img = split.frames[0].image.composite([1.0; 3]);
        assert_eq!(e.colors, img.pixels);
    }
}
