//! The embedded default scene: coloured spheres of constant density, rendered *exactly*.
//!
//! Along a ray the density is piecewise constant between sphere boundaries, so the volume
//! rendering integral has a closed form: on a piece of length ℓ with total density
//! `σ = Σ σ_k` and colour `c = Σ σ_k c_k / σ` (emission–absorption mixture), the piece adds
//! `T·(1 − e^{−σℓ})·c` and multiplies `T` by `e^{−σℓ}`. Cameras sit on a sphere of radius
//! [`CAMERA_RADIUS`] looking at the origin (train: a Fibonacci spiral over the upper
//! hemisphere; val/test: a ring at 30° elevation, between the training views).

use std::path::PathBuf;

use crate::byte_image::ByteImage;
use crate::camera::{Camera, look_at};
use crate::procedural::sky::Sky;
use crate::scene::{Aabb, Frame, SceneSplit, SourceTransform, Split};

/// A ball of constant density and colour.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sphere {
    pub centre: [f32; 3],
    pub radius: f32,
    pub density: f32,
    pub color: [f32; 3],
}

/// Distance of the cameras from the origin.
pub const CAMERA_RADIUS: f32 = 3.0;
/// Horizontal field of view of the cameras (radians).
pub const FOV_X: f32 = 0.75;

/// The analytic scene.
#[derive(Debug, Clone, PartialEq)]
pub struct ProceduralScene {
    pub spheres: Vec<Sphere>,
}

impl Default for ProceduralScene {
    /// Three overlapping spheres (red, green, blue) of different densities in `[−1, 1]³`.
    fn default() -> Self {
        Self {
            spheres: vec![
                Sphere { centre: [0.35, 0.0, 0.0], radius: 0.45, density: 20.0, color: [0.9, 0.15, 0.1] },
                Sphere { centre: [-0.35, 0.25, 0.1], radius: 0.35, density: 8.0, color: [0.1, 0.8, 0.2] },
                Sphere { centre: [0.0, -0.3, -0.4], radius: 0.3, density: 40.0, color: [0.15, 0.25, 0.9] },
            ],
        }
    }
}

impl ProceduralScene {
    /// Density at a point.
    pub fn density(&self, p: [f32; 3]) -> f32 {
        self.spheres
            .iter()
            .filter(|s| (0..3).map(|k| (p[k] - s.centre[k]).powi(2)).sum::<f32>() <= s.radius * s.radius)
            .map(|s| s.density)
            .sum()
    }

    /// The exact colour and opacity of the ray `o + t·d`, `t ∈ [near, far]`, composited on
    /// `background`.
    pub fn render_ray(&self, o: [f32; 3], d: [f32; 3], near: f32, far: f32, background: [f32; 3]) -> ([f32; 3], f32) {
        let (rgb, opacity, _) = self.trace_ray(o, d, near, far, background);
        (rgb, opacity)
    }

    /// [`render_ray`](Self::render_ray) and the exact expected ray parameter `∫ T(t)σ(t)·t dt`
    /// (not divided by the opacity, as a volume renderer's `Σ wᵢtᵢ`). On a piece `[a, a + ℓ]`
    /// of density `k` per unit `t`, entered with transmittance `T`, it adds
    /// `T·(a·(1 − e^{−kℓ}) + (1 − e^{−kℓ}·(1 + kℓ))/k)`.
    pub fn trace_ray(
        &self,
        o: [f32; 3],
        d: [f32; 3],
        near: f32,
        far: f32,
        background: [f32; 3],
    ) -> ([f32; 3], f32, f32) {
        let (o, d) = (o.map(f64::from), d.map(f64::from));
        let mut cuts = vec![f64::from(near), f64::from(far)];
        for s in &self.spheres {
            let c = s.centre.map(f64::from);
            let oc = [o[0] - c[0], o[1] - c[1], o[2] - c[2]];
            let a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            let b = 2.0 * (oc[0] * d[0] + oc[1] * d[1] + oc[2] * d[2]);
            let cc = oc[0] * oc[0] + oc[1] * oc[1] + oc[2] * oc[2] - f64::from(s.radius).powi(2);
            let disc = b * b - 4.0 * a * cc;
            if disc > 0.0 {
                let r = disc.sqrt();
                for t in [(-b - r) / (2.0 * a), (-b + r) / (2.0 * a)] {
                    if t > f64::from(near) && t < f64::from(far) {
                        cuts.push(t);
                    }
                }
            }
        }
        cuts.sort_by(f64::total_cmp);
        let norm = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        let (mut transmittance, mut rgb, mut depth) = (1.0f64, [0.0f64; 3], 0.0f64);
        for w in cuts.windows(2) {
            let mid = (w[0] + w[1]) / 2.0;
            let p = [o[0] + mid * d[0], o[1] + mid * d[1], o[2] + mid * d[2]].map(|v| v as f32);
            let (mut sigma, mut weighted) = (0.0f64, [0.0f64; 3]);
            for s in &self.spheres {
                if (0..3).map(|k| (p[k] - s.centre[k]).powi(2)).sum::<f32>() <= s.radius * s.radius {
                    sigma += f64::from(s.density);
                    for k in 0..3 {
                        weighted[k] += f64::from(s.density) * f64::from(s.color[k]);
                    }
                }
            }
            if sigma > 0.0 {
                let (k, len) = (sigma * norm, w[1] - w[0]);
                let kept = (-k * len).exp();
                let absorbed = 1.0 - kept;
                for c in 0..3 {
                    rgb[c] += transmittance * absorbed * weighted[c] / sigma;
                }
                depth += transmittance * (w[0] * absorbed + (1.0 - kept * (1.0 + k * len)) / k);
                transmittance *= kept;
            }
        }
        let opacity = 1.0 - transmittance;
        ([0, 1, 2].map(|k| (rgb[k] + transmittance * f64::from(background[k])) as f32), opacity as f32, depth as f32)
    }

    /// Camera poses of a split.
    pub fn poses(split: Split, count: usize) -> Vec<[[f32; 4]; 3]> {
        (0..count)
            .map(|i| {
                let (elevation, azimuth) = match split {
                    Split::Train => {
                        // Fibonacci spiral over the upper hemisphere (z ≥ 0.1).
                        let z = 0.1 + 0.85 * (i as f32 + 0.5) / count as f32;
                        (z.asin(), i as f32 * 2.399_963)
                    }
                    // 30° of elevation, written as the literal the scene has always used.
                    #[allow(clippy::approx_constant)]
                    Split::Val | Split::Test => (0.5236, (i as f32 + 0.5) * std::f32::consts::TAU / count as f32),
                };
                let eye = [
                    CAMERA_RADIUS * elevation.cos() * azimuth.cos(),
                    CAMERA_RADIUS * elevation.cos() * azimuth.sin(),
                    CAMERA_RADIUS * elevation.sin(),
                ];
                look_at(eye, [0.0; 3], [0.0, 0.0, 1.0])
            })
            .collect()
    }

    /// Renders a split: `count` views of `size × size` pixels, straight-alpha RGBA (so any
    /// background can be composited later), `near = 1`, `far = 5`, scene box `[−1, 1]³`.
    pub fn split(&self, split: Split, count: usize, size: usize, background: [f32; 3]) -> SceneSplit {
        self.render_split(split, count, size, background, None)
    }

    /// [`split`](Self::split) under `sky`: every pixel is opaque (the spheres composited on
    /// the sky each ray sees), and `far` is the sky's radius, so samplers that honour it reach
    /// the sky. The scene box stays the spheres' `[−1, 1]³`: what lies beyond it is the point.
    /// `background` is only what a model shows where its rays end empty.
    pub fn split_under_sky(
        &self,
        split: Split,
        count: usize,
        size: usize,
        sky: &Sky,
        background: [f32; 3],
    ) -> SceneSplit {
        self.render_split(split, count, size, background, Some(sky))
    }

    fn render_split(
        &self,
        split: Split,
        count: usize,
        size: usize,
        background: [f32; 3],
        sky: Option<&Sky>,
    ) -> SceneSplit {
        let near = CAMERA_RADIUS - 2.0;
        let far = sky.map_or(CAMERA_RADIUS + 2.0, |s| s.radius);
        let frames = Self::poses(split, count)
            .into_iter()
            .enumerate()
            .map(|(i, c2w)| {
                let camera = Camera::from_fov(size, size, FOV_X, c2w);
                let mut data = Vec::with_capacity(size * size * 4);
                for row in 0..size {
                    for col in 0..size {
                        let (o, d) = camera.pixel_ray(row, col);
                        if let Some(sky) = sky {
                            // Opaque: the spheres (all well inside the sky) over the sky's colour.
                            let (rgb, _) = self.render_ray(o, d, near, far, sky.ray_color(o, d));
                            data.extend(rgb.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8));
                            data.push(255);
                            continue;
                        }
                        // Render on black: the result is colour premultiplied by alpha.
                        let (rgb, a) = self.render_ray(o, d, near, far, [0.0; 3]);
                        let straight = |v: f32| if a > 0.0 { (v / a).clamp(0.0, 1.0) } else { 0.0 };
                        data.extend(rgb.map(|v| (straight(v) * 255.0).round() as u8));
                        data.push((a.clamp(0.0, 1.0) * 255.0).round() as u8);
                    }
                }
                Frame {
                    name: format!("{split}_{i:03}"),
                    camera,
                    image: ByteImage { width: size, height: size, channels: 4, data },
                }
            })
            .collect();
        SceneSplit {
            source: PathBuf::from(if sky.is_some() { "(procedural scene under a sky)" } else { "(procedural scene)" }),
            split,
            frames,
            near,
            far,
            scene_box: Aabb::cube(1.0),
            background,
            ndc: None,
            warnings: Vec::new(),
            to_source: SourceTransform::IDENTITY,
            points: Vec::new(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_single_sphere_through_its_centre_matches_beer_lambert() {
        let s = Sphere { centre: [0.0; 3], radius: 0.5, density: 2.0, color: [0.2, 0.4, 0.6] };
        let scene = ProceduralScene { spheres: vec![s] };
        let (rgb, a) = scene.render_ray([0.0, 0.0, 3.0], [0.0, 0.0, -1.0], 1.0, 5.0, [1.0; 3]);
        let want = 1.0 - (-2.0f32 * 1.0).exp(); // chord length 1
        assert!((a - want).abs() < 1e-6);
        assert!((rgb[0] - (0.2 * want + (1.0 - want))).abs() < 1e-6);
        // A ray that misses shows the background.
        let (rgb, a) = scene.render_ray([0.0, 2.0, 3.0], [0.0, 0.0, -1.0], 1.0, 5.0, [0.3, 0.3, 0.3]);
        assert_eq!((rgb, a), ([0.3; 3], 0.0));
    }

    #[test]
    fn expected_depth_of_a_slab_matches_numerical_integration() {
        // Through the centre of one sphere, with an unnormalised direction: the chord is
        // t ∈ [2.5, 3.5] / |d|; integrate T(t)·σ|d|·t by the midpoint rule as the oracle.
        let s = Sphere { centre: [0.0; 3], radius: 0.5, density: 3.0, color: [1.0; 3] };
        let scene = ProceduralScene { spheres: vec![s] };
        let d = [0.0, 0.0, -2.0];
        let (_, a, depth) = scene.trace_ray([0.0, 0.0, 3.0], d, 0.5, 5.0, [0.0; 3]);
        let (k, t0, t1, n) = (3.0f64 * 2.0, 1.25f64, 1.75f64, 200_000);
        let h = (t1 - t0) / n as f64;
        let want: f64 = (0..n)
            .map(|i| {
                let t = t0 + (i as f64 + 0.5) * h;
                (-k * (t - t0)).exp() * k * t * h
            })
            .sum();
        assert!((f64::from(depth) - want).abs() < 1e-5, "{depth} vs {want}");
        assert!((f64::from(a) - (1.0 - (-k * 0.5).exp())).abs() < 1e-6);
        // Normalised by the opacity it lies inside the chord, nearer the front.
        let mean = depth / a;
        assert!(mean > 1.25 && mean < 1.5, "{mean}");
    }

    #[test]
    fn views_look_at_the_origin_and_are_deterministic() {
        let scene = ProceduralScene::default();
        let a = scene.split(Split::Train, 6, 16, [1.0; 3]);
        assert_eq!(a, scene.split(Split::Train, 6, 16, [1.0; 3]));
        for f in &a.frames {
            let (u, v, depth) = f.camera.project([0.0; 3]).expect("origin in front");
            assert!((u - 8.0).abs() < 1e-3 && (v - 8.0).abs() < 1e-3 && (depth - CAMERA_RADIUS).abs() < 1e-4);
        }
        // The centre pixels see the spheres: opaque.
        assert!(a.frames.iter().all(|f| f.image.alpha(8 * 16 + 8) > 0.5));
    }

    #[test]
    fn under_the_sky_every_pixel_is_opaque_and_the_background_is_the_sky() {
        let scene = ProceduralScene::default();
        let sky = Sky::default();
        let split = scene.split_under_sky(Split::Val, 2, 16, &sky, [1.0; 3]);
        assert_eq!(split.far, sky.radius);
        let f = &split.frames[0];
        assert!((0..16 * 16).all(|i| f.image.alpha(i) == 1.0));
        // A corner pixel misses the spheres: its colour is the sky's along that ray.
        let (o, d) = f.camera.pixel_ray(0, 0);
        assert_eq!(scene.render_ray(o, d, split.near, split.far, [0.0; 3]).1, 0.0, "the corner misses the spheres");
        let want = sky.ray_color(o, d).map(|v| (v * 255.0).round() as u8);
        assert_eq!(&f.image.data[..3], &want);
        // The centre pixel sees the spheres, as without the sky.
        let plain = scene.split(Split::Val, 2, 16, [1.0; 3]);
        assert!(plain.frames[0].image.alpha(8 * 16 + 8) > 0.99);
        assert_eq!(f.image.data[(8 * 16 + 8) * 4..][..3], plain.frames[0].image.data[(8 * 16 + 8) * 4..][..3]);
    }
}
