//! Pinhole cameras and the rays through their pixels.
//!
//! Conventions (pinned by tests):
//! - **Camera frame**: OpenGL/Blender — x right, y up, the camera looks down **−z**.
//! - **Pose**: `c2w` is the 3×4 camera-to-world matrix `[R | t]` (row-major); a world point is
//!   `X = R·x_cam + t`, and `t` is the camera centre.
//! - **Pixels**: pixel `(row, col)` is the unit square `[col, col+1) × [row, row+1)` in image
//!   coordinates (u right, v down from the top-left corner); rays go through the **pixel
//!   centre** `(col + 0.5, row + 0.5)`.
//! - **Direction**: `d = R·((u − cx)/fx, −(v − cy)/fy, −1)` is *not* normalised: its camera-z
//!   component is −1, so a ray parameter `t` is the depth along the optical axis, and `near`/`far`
//!   are depths (the NeRF convention). Colour heads receive `d/|d|`.
//! - **Lens distortion** (optional): OpenCV's radial-tangential model on normalised image
//!   coordinates with y down, `x_d = x(1 + k₁r² + k₂r⁴) + 2p₁xy + p₂(r² + 2x²)`,
//!   `y_d = y(1 + k₁r² + k₂r⁴) + p₁(r² + 2y²) + 2p₂xy` (instant-ngp's `k1 k2 p1 p2`). Rays are
//!   undistorted by Newton iterations; `project` applies the distortion.

use crate::vector::{cross, normalize, sub};

/// Radial-tangential lens distortion coefficients.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Distortion {
    pub k1: f32,
    pub k2: f32,
    pub p1: f32,
    pub p2: f32,
}

impl Distortion {
    /// Distorts normalised coordinates (y down).
    pub fn apply(&self, x: f32, y: f32) -> (f32, f32) {
        let r2 = x * x + y * y;
        let radial = 1.0 + self.k1 * r2 + self.k2 * r2 * r2;
        (
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Inverts [`Distortion::apply`] by Newton's method (10 iterations, from the distorted point).
    pub fn undistort(&self, xd: f32, yd: f32) -> (f32, f32) {
        let (mut x, mut y) = (f64::from(xd), f64::from(yd));
        let (k1, k2, p1, p2) = (f64::from(self.k1), f64::from(self.k2), f64::from(self.p1), f64::from(self.p2));
        for _ in 0..10 {
            let r2 = x * x + y * y;
            let radial = 1.0 + k1 * r2 + k2 * r2 * r2;
            let fx = x * radial + 2.0 * p1 * x * y + p2 * (r2 + 2.0 * x * x) - f64::from(xd);
            let fy = y * radial + p1 * (r2 + 2.0 * y * y) + 2.0 * p2 * x * y - f64::from(yd);
            let dradial = |c: f64| (2.0 * k1 + 4.0 * k2 * r2) * c; // ∂radial/∂c = dradial(c)
            let j00 = radial + x * dradial(x) + 2.0 * p1 * y + 6.0 * p2 * x;
            let j01 = x * dradial(y) + 2.0 * p1 * x + 2.0 * p2 * y;
            let j10 = y * dradial(x) + 2.0 * p1 * x + 2.0 * p2 * y;
            let j11 = radial + y * dradial(y) + 6.0 * p1 * y + 2.0 * p2 * x;
            let det = j00 * j11 - j01 * j10;
            if det.abs() < 1e-12 {
                break;
            }
            x -= (fx * j11 - fy * j01) / det;
            y -= (fy * j00 - fx * j10) / det;
        }
        (x as f32, y as f32)
    }
}

/// A pinhole camera with a camera-to-world pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Camera {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    pub width: usize,
    pub height: usize,
    /// Row-major 3×4 `[R | t]`, camera to world.
    pub c2w: [[f32; 4]; 3],
    /// Lens distortion, if any.
    pub distortion: Option<Distortion>,
}

/// How far `RᵀR` may be from the identity (and `det R` from 1) for a pose to count as rigid:
/// poses stored as f32 after a recentring are orthonormal to about 1e-6.
pub const ROTATION_TOLERANCE: f32 = 1e-3;

impl Camera {
    /// Why this camera cannot make meaningful rays, if it cannot: a value that is not finite,
    /// a focal length that is not positive, an image with no pixels, or a rotation that is not
    /// orthonormal with determinant +1 (a scaled, sheared or mirrored pose; a zero matrix).
    pub fn problem(&self) -> Option<String> {
        let intrinsics = [self.fx, self.fy, self.cx, self.cy];
        if !intrinsics.iter().chain(self.c2w.iter().flatten()).all(|v| v.is_finite()) {
            return Some("has a value that is not finite".into());
        }
        if !(self.fx > 0.0 && self.fy > 0.0) {
            return Some(format!("focal length ({}, {}) must be positive", self.fx, self.fy));
        }
        if self.width == 0 || self.height == 0 {
            return Some(format!("image is {}x{}", self.width, self.height));
        }
        let col = |c: usize| [self.c2w[0][c], self.c2w[1][c], self.c2w[2][c]];
        for a in 0..3 {
            for b in 0..3 {
                let want = if a == b { 1.0 } else { 0.0 };
                let got = crate::vector::dot(col(a), col(b));
                if (got - want).abs() > ROTATION_TOLERANCE {
                    return Some(format!(
                        "rotation is not orthonormal (column {a} · column {b} = {got}, not {want}): a scaled, sheared \
                         or degenerate pose"
                    ));
                }
            }
        }
        let det = crate::vector::dot(crate::vector::cross(col(0), col(1)), col(2));
        if (det - 1.0).abs() > ROTATION_TOLERANCE {
            return Some(format!("rotation has determinant {det}, not 1 (a mirrored pose)"));
        }
        None
    }
}

/// Rays on the CPU, row-major `[n, 3]` origins and directions.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Rays {
    pub origins: Vec<f32>,
    pub directions: Vec<f32>,
}

impl Rays {
    /// Number of rays.
    pub fn len(&self) -> usize {
        self.origins.len() / 3
    }

    /// True when there are no rays.
    pub fn is_empty(&self) -> bool {
        self.origins.is_empty()
    }
}

/// The camera-to-world pose of a camera at `eye` looking at `target`, with `up` projected to
/// the image's up direction (OpenGL: the camera looks down its −z).
pub fn look_at(eye: [f32; 3], target: [f32; 3], up: [f32; 3]) -> [[f32; 4]; 3] {
    let back = normalize(sub(eye, target));
    let mut right = cross(up, back);
    if right.iter().map(|v| v * v).sum::<f32>() < 1e-10 {
        right = cross([0.0, 1.0, 0.0], back); // `up` parallel to the view: pick another
    }
    let right = normalize(right);
    let up = cross(back, right);
    [[right[0], up[0], back[0], eye[0]], [right[1], up[1], back[1], eye[1]], [right[2], up[2], back[2], eye[2]]]
}

/// The identity pose.
pub const IDENTITY_POSE: [[f32; 4]; 3] = [[1.0, 0.0, 0.0, 0.0], [0.0, 1.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0]];

impl Camera {
    /// A camera for a `width × height` image whose file gives the intrinsics `[fx, fy, cx, cy]`
    /// for an image `scale = (width/w_file, height/h_file)` times smaller or larger (a
    /// downscaled copy): each is scaled along its own axis.
    pub fn scaled(
        intrinsics: [f64; 4],
        scale: (f64, f64),
        (width, height): (usize, usize),
        c2w: [[f32; 4]; 3],
        distortion: Option<Distortion>,
    ) -> Self {
        let [fx, fy, cx, cy] = intrinsics;
        let (sx, sy) = scale;
        Self {
            fx: (fx * sx) as f32,
            fy: (fy * sy) as f32,
            cx: (cx * sx) as f32,
            cy: (cy * sy) as f32,
            width,
            height,
            c2w,
            distortion,
        }
    }

    /// A camera with horizontal field of view `fov_x` (radians), square pixels, centred
    /// principal point (`cx = width/2`, `cy = height/2`).
    pub fn from_fov(width: usize, height: usize, fov_x: f32, c2w: [[f32; 4]; 3]) -> Self {
        let f = 0.5 * width as f32 / (0.5 * fov_x).tan();
        Self { fx: f, fy: f, cx: width as f32 / 2.0, cy: height as f32 / 2.0, width, height, c2w, distortion: None }
    }

    /// The camera centre in world coordinates.
    pub fn centre(&self) -> [f32; 3] {
        [self.c2w[0][3], self.c2w[1][3], self.c2w[2][3]]
    }

    fn rotate(&self, v: [f32; 3]) -> [f32; 3] {
        let m = &self.c2w;
        [
            m[0][0] * v[0] + m[0][1] * v[1] + m[0][2] * v[2],
            m[1][0] * v[0] + m[1][1] * v[1] + m[1][2] * v[2],
            m[2][0] * v[0] + m[2][1] * v[1] + m[2][2] * v[2],
        ]
    }

    /// The ray through image point `(u, v)` (pixel units, origin at the top-left corner).
    pub fn ray_at(&self, u: f32, v: f32) -> ([f32; 3], [f32; 3]) {
        let (mut x, mut y) = ((u - self.cx) / self.fx, (v - self.cy) / self.fy);
        if let Some(d) = &self.distortion {
            (x, y) = d.undistort(x, y);
        }
        let d_cam = [x, -y, -1.0];
        (self.centre(), self.rotate(d_cam))
    }

    /// The ray through the centre of pixel `(row, col)`.
    pub fn pixel_ray(&self, row: usize, col: usize) -> ([f32; 3], [f32; 3]) {
        self.ray_at(col as f32 + 0.5, row as f32 + 0.5)
    }

    /// Rays through every pixel centre, row-major.
    pub fn rays(&self) -> Rays {
        let mut rays = Rays::default();
        for row in 0..self.height {
            for col in 0..self.width {
                let (o, d) = self.pixel_ray(row, col);
                rays.origins.extend_from_slice(&o);
                rays.directions.extend_from_slice(&d);
            }
        }
        rays
    }

    /// Projects a world point to image coordinates `(u, v)` and its depth along the optical
    /// axis; `None` for points behind the camera.
    pub fn project(&self, p: [f32; 3]) -> Option<(f32, f32, f32)> {
        let m = &self.c2w;
        let q = [p[0] - m[0][3], p[1] - m[1][3], p[2] - m[2][3]];
        // x_cam = Rᵀ q
        let x = [
            m[0][0] * q[0] + m[1][0] * q[1] + m[2][0] * q[2],
            m[0][1] * q[0] + m[1][1] * q[1] + m[2][1] * q[2],
            m[0][2] * q[0] + m[1][2] * q[1] + m[2][2] * q[2],
        ];
        let depth = -x[2];
        if depth <= 0.0 {
            return None;
        }
        let (mut nx, mut ny) = (x[0] / depth, -x[1] / depth);
        if let Some(d) = &self.distortion {
            (nx, ny) = d.apply(nx, ny);
        }
        Some((self.cx + self.fx * nx, self.cy + self.fy * ny, depth))
    }
}

/// Maps rays of a forward-facing camera to normalised device coordinates (NeRF, appendix C):
/// origins are first moved to the plane `z = −near`, then
/// `o' = (−fx/(W/2)·ox/oz, −fy/(H/2)·oy/oz, 1 + 2·near/oz)` and
/// `d' = (−fx/(W/2)·(dx/dz − ox/oz), −fy/(H/2)·(dy/dz − oy/oz), −2·near/oz)`.
/// In NDC the scene between `near` and infinity maps to `t ∈ [0, 1]`.
pub fn ndc_rays(rays: &Rays, fx: f32, fy: f32, width: usize, height: usize, near: f32) -> Rays {
    let (w2, h2) = (width as f32 / 2.0, height as f32 / 2.0);
    let mut out = Rays::default();
    for i in 0..rays.len() {
        let o = &rays.origins[i * 3..i * 3 + 3];
        let d = &rays.directions[i * 3..i * 3 + 3];
        let t = -(near + o[2]) / d[2];
        let o = [o[0] + t * d[0], o[1] + t * d[1], o[2] + t * d[2]];
        out.origins.extend_from_slice(&[-fx / w2 * o[0] / o[2], -fy / h2 * o[1] / o[2], 1.0 + 2.0 * near / o[2]]);
        out.directions.extend_from_slice(&[
            -fx / w2 * (d[0] / d[2] - o[0] / o[2]),
            -fy / h2 * (d[1] / d[2] - o[1] / o[2]),
            -2.0 * near / o[2],
        ]);
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f32; 3], b: [f32; 3], tol: f32) -> bool {
        a.iter().zip(&b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn centre_ray_of_identity_camera_looks_down_minus_z() {
        let cam = Camera::from_fov(4, 4, 1.0, IDENTITY_POSE);
        // The principal point (2, 2) is the corner shared by the four central pixels.
        let (o, d) = cam.ray_at(2.0, 2.0);
        assert_eq!(o, [0.0, 0.0, 0.0]);
        assert_eq!(d, [0.0, 0.0, -1.0]);
        // Half-pixel convention: pixel (0, 0) is sampled at (0.5, 0.5): up and to the left.
        let (_, d) = cam.pixel_ray(0, 0);
        let f = cam.fx;
        assert!(close(d, [-1.5 / f, 1.5 / f, -1.0], 1e-7), "{d:?}");
        // An odd-sized camera's central pixel is exactly on the axis.
        let cam = Camera::from_fov(5, 3, 1.0, IDENTITY_POSE);
        assert_eq!(cam.pixel_ray(1, 2).1, [0.0, 0.0, -1.0]);
    }

    #[test]
    fn projected_points_lie_on_their_pixel_ray() {
        // A rotated, translated camera: 30° about y, then moved.
        let (s, c) = (0.5f32, 0.75f32.sqrt());
        let pose = [[c, 0.0, s, 1.0], [0.0, 1.0, 0.0, -2.0], [-s, 0.0, c, 3.0]];
        let mut cam =
            Camera { fx: 50.0, fy: 55.0, cx: 31.0, cy: 24.5, width: 64, height: 48, c2w: pose, distortion: None };
        for distortion in [None, Some(Distortion { k1: 0.0578, k2: -0.0805, p1: -0.00098, p2: 0.00016 })] {
            cam.distortion = distortion;
            for p in [[0.3f32, -1.7, 0.2], [2.0, -2.5, -1.0], [1.2, -1.0, 0.5]] {
                let (u, v, depth) = cam.project(p).expect("in front");
                let (o, d) = cam.ray_at(u, v);
                let q = [o[0] + depth * d[0], o[1] + depth * d[1], o[2] + depth * d[2]];
                assert!(close(q, p, 1e-4), "{distortion:?}: {q:?} vs {p:?}");
            }
        }
        assert!(cam.project([1.0 + 10.0 * s, -2.0, 3.0 + 10.0 * c]).is_none(), "behind the camera");
    }

    #[test]
    fn undistort_inverts_distort() {
        let d = Distortion { k1: 0.0578, k2: -0.0805, p1: -0.00098, p2: 0.00016 };
        for (x, y) in [(0.0f32, 0.0f32), (0.3, -0.2), (-0.45, 0.6), (0.7, 0.1)] {
            let (xd, yd) = d.apply(x, y);
            let (ux, uy) = d.undistort(xd, yd);
            assert!((ux - x).abs() < 1e-6 && (uy - y).abs() < 1e-6, "{x},{y} -> {ux},{uy}");
        }
        // A pure radial k1 moves a point at r = 0.5 outwards by k1·r³.
        let r = Distortion { k1: 0.1, ..Distortion::default() };
        assert!((r.apply(0.5, 0.0).0 - (0.5 + 0.1 * 0.125)).abs() < 1e-7);
    }

    #[test]
    fn ndc_maps_near_to_minus_one_and_infinity_to_one() {
        let cam = Camera::from_fov(8, 6, 1.0, IDENTITY_POSE);
        let rays = cam.rays();
        let ndc = ndc_rays(&rays, cam.fx, cam.fy, 8, 6, 1.0);
        for i in 0..rays.len() {
            let (oz, dz) = (ndc.origins[i * 3 + 2], ndc.directions[i * 3 + 2]);
            assert!((oz + 1.0).abs() < 1e-6, "near plane → z = −1");
            assert!((oz + dz - 1.0).abs() < 1e-6, "t = 1 reaches z = +1 (infinity)");
            // x, y of the origin are within the image's NDC square.
            assert!(ndc.origins[i * 3].abs() <= 1.0 && ndc.origins[i * 3 + 1].abs() <= 1.0);
        }
    }
}
