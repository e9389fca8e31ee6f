//! An unbounded variant of the embedded scene: the spheres under a far, opaque, textured sky.
//!
//! The sky is the inside of a sphere of radius [`SKY_RADIUS`] about the origin, eight times the
//! cameras' distance and 25 times the spheres' box: every pixel that misses the spheres sees
//! it, so the images are opaque and a model bounded by the spheres' box must paint the sky onto
//! its walls (where it moves with the viewpoint), while one that models space beyond its box
//! (mip-NeRF 360's contraction) can put it where it is. Its colour depends only on the
//! direction from the origin to the hit point: a vertical gradient (sky above the horizon,
//! ground below) times a smooth pattern of 12 periods around and 6 up, so that the background
//! has detail a smeared wall cannot reproduce.

/// Radius of the sky sphere (world units; the cameras sit at radius 3, the spheres in `[−1, 1]³`).
pub const SKY_RADIUS: f32 = 25.0;

/// The far sky sphere.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Sky {
    pub radius: f32,
}

impl Default for Sky {
    fn default() -> Self {
        Self { radius: SKY_RADIUS }
    }
}

impl Sky {
    /// The ray parameter where `o + t·d` leaves the sphere (the positive root of
    /// `|o + t·d|² = r²`), or `None` when the ray starts outside it and misses.
    pub fn hit(&self, o: [f32; 3], d: [f32; 3]) -> Option<f32> {
        let (o, d) = (o.map(f64::from), d.map(f64::from));
        let a = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
        let b = o[0] * d[0] + o[1] * d[1] + o[2] * d[2];
        let c = o[0] * o[0] + o[1] * o[1] + o[2] * o[2] - f64::from(self.radius).powi(2);
        let disc = b * b - a * c;
        if a == 0.0 || disc < 0.0 {
            return None;
        }
        let t = (-b + disc.sqrt()) / a;
        (t > 0.0).then_some(t as f32)
    }

    /// The sky's colour in direction `u` from the origin (any length but zero).
    pub fn color(u: [f32; 3]) -> [f32; 3] {
        let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt().max(1e-12);
        let s = (u[2] / n).clamp(-1.0, 1.0); // sine of the elevation
        let elevation = s.asin();
        let azimuth = u[1].atan2(u[0]);
        let lerp = |a: [f32; 3], b: [f32; 3], w: f32| [0, 1, 2].map(|k| a[k] + (b[k] - a[k]) * w);
        let base = if s >= 0.0 {
            lerp([0.80, 0.86, 0.92], [0.22, 0.42, 0.82], s)
        } else {
            lerp([0.58, 0.52, 0.40], [0.30, 0.24, 0.16], -s)
        };
        let pattern = 0.8 + 0.2 * (12.0 * azimuth).sin() * (6.0 * elevation).cos();
        base.map(|v| (v * pattern).clamp(0.0, 1.0))
    }

    /// The colour a ray from `o` along `d` sees on the sky (black if it misses, which a ray
    /// from inside never does).
    pub fn ray_color(&self, o: [f32; 3], d: [f32; 3]) -> [f32; 3] {
        match self.hit(o, d) {
            Some(t) => Self::color([0, 1, 2].map(|k| o[k] + t * d[k])),
            None => [0.0; 3],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_ray_from_the_centre_hits_the_sky_at_its_radius_for_any_direction_length() {
        let sky = Sky::default();
        for d in [[1.0f32, 0.0, 0.0], [0.0, -2.0, 0.0], [0.3, 0.4, 0.5]] {
            let t = sky.hit([0.0; 3], d).expect("inside");
            let len = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            assert!((t * len - SKY_RADIUS).abs() < 1e-4, "{t} {len}");
        }
        // From a camera at radius 3, looking back through the origin: 3 + 25 along the ray.
        let t = sky.hit([0.0, 0.0, 3.0], [0.0, 0.0, -1.0]).expect("inside");
        assert!((t - 28.0).abs() < 1e-4);
        // Outside and looking away: no hit.
        assert_eq!(sky.hit([0.0, 0.0, 30.0], [0.0, 0.0, 1.0]), None);
    }

    #[test]
    fn the_sky_is_blue_above_brown_below_and_has_detail_around() {
        let up = Sky::color([0.0, 0.0, 1.0]);
        let down = Sky::color([0.0, 0.0, -1.0]);
        assert!(up[2] > up[0] + 0.3, "{up:?}");
        assert!(down[0] > down[2] + 0.05, "{down:?}");
        // Twelve periods around the horizon: a quarter period apart the pattern swings ±20 %.
        let quarter = std::f32::consts::TAU / 48.0;
        let (a, b) = (
            Sky::color([quarter.cos(), quarter.sin(), 0.0]),
            Sky::color([(3.0 * quarter).cos(), (3.0 * quarter).sin(), 0.0]),
        );
        assert!((a[0] / b[0] - 1.0 / 0.6).abs() < 1e-3, "{a:?} {b:?}");
        // Colours stay in [0, 1].
        for i in 0..200 {
            let (e, az) = (i as f32 * 0.31, i as f32 * 1.7);
            let c = Sky::color([e.cos() * az.cos(), e.cos() * az.sin(), e.sin()]);
            assert!(c.iter().all(|v| (0.0..=1.0).contains(v)), "{c:?}");
        }
    }
}
