//! Where a multiplane image's planes sit and how a ray sees them (Zhou et al. 2018,
//! "Stereo Magnification").
//!
//! **Convention.** The MPI lives in a *reference camera* (OpenGL: it looks down its −z, image
//! `v` grows downwards). Plane `k` is the fronto-parallel plane at depth `d_k` in front of it
//! (`z_ref = −d_k`); the depths are spaced evenly in inverse depth (disparity) from
//! `1/near` (`k = 0`, the nearest) to `1/far` (`k = D − 1`, the farthest; `far = ∞` is
//! allowed in NDC and puts the last plane at disparity 0). Each plane is an RGBA texture of
//! `width × height` texels; texel `(i, j)` has its centre at texture pixel `(j + ½, i + ½)`, and
//! the reference intrinsics `fx, fy, cx, cy` are in texture pixels, so a point `X` (reference
//! camera frame) on plane `k` is at texture pixel `u = cx + fx·X_x/d_k`, `v = cy − fy·X_y/d_k`.
//! The texture usually covers more than the reference image (`padding`), so that views beside
//! the reference camera still see planes.
//!
//! **Warping.** A target pixel sees plane `k` where its ray meets the plane; that point's
//! texture pixel is the plane-induced homography `H_k` applied to the target pixel
//! ([`MpiGeometry::homography`]: `H_k = B·(I − c·nᵀ/(d_k + c_z))·R·A`, with `[R | c]` the target
//! pose in the reference frame, `n = (0, 0, 1)`, `A` the target's pixel-to-ray matrix and `B` the
//! reference projection). [`MpiGeometry::samples`] evaluates exactly that per ray, as a
//! ray–plane intersection followed by the projection, so that random training rays from many
//! images warp like whole frames (a test checks it against `H_k`). Texels are read by bilinear
//! interpolation; corners outside the texture count as transparent black (zero weight), so a
//! plane ends at its border.
//!
//! **Ray frames.** World rays are moved into the reference frame (`[R | c]`, its pose). Rays in
//! NDC (forward-facing scenes, NeRF appendix C, `ndc` set) are already in the frame of the
//! average pose, which the LLFF loader makes the identity: there plane `k` is the NDC plane
//! `z' = 1 − 2·near_ndc/d_k` and `X_x/d_k = x'·(W/2)/f_ndc`, `X_y/d_k = y'·(H/2)/f_ndc`. The
//! ray parameter `t` of each plane hit is what the renderer reports as depth (NDC `t` in NDC,
//! as for the other models).

use nerf_data::{NdcSpace, RayBatchCpu};
use serde::{Deserialize, Serialize};

/// The NDC mapping of a forward-facing scene, as the MPI needs it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct MpiNdc {
    pub fx: f32,
    pub fy: f32,
    pub width: usize,
    pub height: usize,
    pub near: f32,
}

impl From<&NdcSpace> for MpiNdc {
    fn from(n: &NdcSpace) -> Self {
        Self { fx: n.fx, fy: n.fy, width: n.width, height: n.height, near: n.near }
    }
}

/// The planes of an MPI and its reference camera (see the module docs).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MpiGeometry {
    /// Plane depths along the reference camera's axis, nearest first (`∞` only in NDC).
    pub depths: Vec<f32>,
    /// Texture size in texels.
    pub width: usize,
    pub height: usize,
    /// Reference intrinsics in texture pixels.
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
    /// Reference camera-to-world pose (world rays only; NDC rays are in the reference frame).
    pub pose: [[f32; 4]; 3],
    /// Set when rays arrive in NDC.
    pub ndc: Option<MpiNdc>,
}

/// `D` depths evenly spaced in disparity from `1/near` to `1/far` (nearest first).
pub fn plane_depths(near: f32, far: f32, planes: usize) -> Vec<f32> {
    let (a, b) = (1.0 / f64::from(near), if far.is_finite() { 1.0 / f64::from(far) } else { 0.0 });
    if planes == 1 {
        return vec![near];
    }
    (0..planes)
        .map(|k| {
            let disparity = a + (b - a) * k as f64 / (planes - 1) as f64;
            if disparity <= 0.0 { f32::INFINITY } else { (1.0 / disparity) as f32 }
        })
        .collect()
}

/// Per ray and plane: the four bilinear corners (texel rows `i·W + j` of that plane's texture;
/// zero-weight corners point at row 0) and the ray parameter of the hit.
#[derive(Debug, Clone, PartialEq)]
pub struct PlaneSamples {
    pub rays: usize,
    pub planes: usize,
    /// `[rays · planes · 4]` texel rows within each plane.
    pub corners: Vec<i32>,
    /// `[rays · planes · 4]` bilinear weights (0 outside the texture or behind the ray).
    pub weights: Vec<f32>,
    /// `[rays · planes]` ray parameter of each plane hit, ascending along each ray.
    pub t: Vec<f32>,
    /// `[rays]` `|d|` of each ray (world length per unit of `t`).
    pub ray_norm: Vec<f32>,
    /// `[rays · planes · 4]` whether each corner belongs to a 2×2 neighbourhood fully inside
    /// the texture (the total-variation term uses those only).
    pub inside: Vec<bool>,
}

impl PlaneSamples {
    /// The corner rows of plane `k` only, ray by ray: `[rays · 4]`.
    pub fn plane_corners(&self, k: usize) -> Vec<i32> {
        (0..self.rays)
            .flat_map(|r| self.corners[(r * self.planes + k) * 4..(r * self.planes + k + 1) * 4].iter().copied())
            .collect()
    }
}

impl MpiGeometry {
    /// Number of planes.
    pub fn planes(&self) -> usize {
        self.depths.len()
    }

    /// Texels in the whole stack.
    pub fn texels(&self) -> usize {
        self.planes() * self.width * self.height
    }

    /// The texture pixel `(u, v)` and ray parameter `t` where a ray meets plane `k`; `None`
    /// when it never does in front of its origin.
    pub fn hit(&self, origin: [f32; 3], direction: [f32; 3], k: usize) -> Option<(f64, f64, f64)> {
        let d = f64::from(self.depths[k]);
        let (o, r) = (origin.map(f64::from), direction.map(f64::from));
        let (xn, yn, t) = match &self.ndc {
            Some(n) => {
                let z = if d.is_finite() { 1.0 - 2.0 * f64::from(n.near) / d } else { 1.0 };
                if r[2].abs() < 1e-12 {
                    return None;
                }
                let t = (z - o[2]) / r[2];
                let (x, y) = (o[0] + t * r[0], o[1] + t * r[1]);
                (x * 0.5 * n.width as f64 / f64::from(n.fx), y * 0.5 * n.height as f64 / f64::from(n.fy), t)
            }
            None => {
                let m = self.pose.map(|row| row.map(f64::from));
                let q = [o[0] - m[0][3], o[1] - m[1][3], o[2] - m[2][3]];
                // Rᵀ·q, Rᵀ·r: the ray in the reference frame.
                let rt = |v: [f64; 3]| [0, 1, 2].map(|c| m[0][c] * v[0] + m[1][c] * v[1] + m[2][c] * v[2]);
                let (o, r) = (rt(q), rt(r));
                if r[2].abs() < 1e-12 || !d.is_finite() {
                    return None;
                }
                let t = (-d - o[2]) / r[2];
                ((o[0] + t * r[0]) / d, (o[1] + t * r[1]) / d, t)
            }
        };
        if !(t >= 0.0 && t.is_finite()) {
            return None;
        }
        Some((f64::from(self.cx) + f64::from(self.fx) * xn, f64::from(self.cy) - f64::from(self.fy) * yn, t))
    }

    /// The plane-induced homography of plane `k` for a target pinhole camera (world MPIs):
    /// `H · (u, v, 1)ᵀ ∝ (u', v', 1)ᵀ` maps a target pixel to the texture pixel its ray meets.
    pub fn homography(&self, target: &nerf_data::Camera, k: usize) -> [[f64; 3]; 3] {
        let d = f64::from(self.depths[k]);
        let p = self.pose.map(|row| row.map(f64::from));
        let q = target.c2w.map(|row| row.map(f64::from));
        // [R | c] = ref⁻¹ · target.
        let mut rel = [[0.0; 4]; 3];
        for r in 0..3 {
            for col in 0..4 {
                let mut v = 0.0;
                for i in 0..3 {
                    v += p[i][r] * (q[i][col] - if col == 3 { p[i][3] } else { 0.0 });
                }
                rel[r][col] = v;
            }
        }
        let c = [rel[0][3], rel[1][3], rel[2][3]];
        let (fx, fy, cx, cy) = (f64::from(target.fx), f64::from(target.fy), f64::from(target.cx), f64::from(target.cy));
        let a = [[1.0 / fx, 0.0, -cx / fx], [0.0, -1.0 / fy, cy / fy], [0.0, 0.0, -1.0]];
        let mut g = [[0.0; 3]; 3];
        for r in 0..3 {
            for col in 0..3 {
                g[r][col] = f64::from(u8::from(r == col)) - if col == 2 { c[r] / (d + c[2]) } else { 0.0 };
            }
        }
        let (rfx, rfy, rcx, rcy) = (f64::from(self.fx), f64::from(self.fy), f64::from(self.cx), f64::from(self.cy));
        let b = [[rfx, 0.0, -rcx], [0.0, -rfy, -rcy], [0.0, 0.0, -1.0]];
        let rot = [0, 1, 2].map(|r| [rel[r][0], rel[r][1], rel[r][2]]);
        matmul(b, matmul(g, matmul(rot, a)))
    }

    /// The bilinear corners and hits of every ray with every plane.
    pub fn samples(&self, rays: &RayBatchCpu) -> PlaneSamples {
        let (n, planes) = (rays.len(), self.planes());
        let (w, h) = (self.width as i64, self.height as i64);
        let mut out = PlaneSamples {
            rays: n,
            planes,
            corners: vec![0; n * planes * 4],
            weights: vec![0.0; n * planes * 4],
            t: vec![0.0; n * planes],
            ray_norm: Vec::with_capacity(n),
            inside: vec![false; n * planes * 4],
        };
        for r in 0..n {
            let o = [rays.origins[3 * r], rays.origins[3 * r + 1], rays.origins[3 * r + 2]];
            let d = [rays.directions[3 * r], rays.directions[3 * r + 1], rays.directions[3 * r + 2]];
            out.ray_norm.push((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt());
            let mut last_t = 0.0f32;
            for k in 0..planes {
                let s = r * planes + k;
                let Some((u, v, t)) = self.hit(o, d, k) else {
                    out.t[s] = last_t;
                    continue;
                };
                out.t[s] = (t as f32).max(last_t);
                last_t = out.t[s];
                let (x, y) = (u - 0.5, v - 0.5);
                let (j0, i0) = (x.floor() as i64, y.floor() as i64);
                let (a, b) = ((x - j0 as f64) as f32, (y - i0 as f64) as f32);
                let full = j0 >= 0 && i0 >= 0 && j0 + 1 < w && i0 + 1 < h;
                for (c, (di, dj, wt)) in
                    [(0, 0, (1.0 - a) * (1.0 - b)), (0, 1, a * (1.0 - b)), (1, 0, (1.0 - a) * b), (1, 1, a * b)]
                        .into_iter()
                        .enumerate()
                {
                    let (i, j) = (i0 + di, j0 + dj);
                    if (0..h).contains(&i) && (0..w).contains(&j) {
                        out.corners[s * 4 + c] = (i * w + j) as i32;
                        out.weights[s * 4 + c] = wt;
                        out.inside[s * 4 + c] = full;
                    }
                }
            }
        }
        out
    }
}

fn matmul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut out = [[0.0; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            out[r][c] = (0..3).map(|k| a[r][k] * b[k][c]).sum();
        }
    }
    out
}

/// Applies a homography to a pixel.
pub fn apply_homography(h: &[[f64; 3]; 3], u: f64, v: f64) -> (f64, f64) {
    let p = [0, 1, 2].map(|r| h[r][0] * u + h[r][1] * v + h[r][2]);
    (p[0] / p[2], p[1] / p[2])
}
