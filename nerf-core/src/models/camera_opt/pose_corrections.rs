//! Per-training-image pose corrections, nerfacto's camera optimiser (SO3 × R3): image `i`
//! has a rotation `ωᵢ` (axis-angle, radians) and a translation `τᵢ` (scene units), both zero
//! at the start and trained as their own parameter group (`[train.pose]`). A ray of image `i`
//! is corrected about its own origin, the camera centre:
//!
//! `o' = o + τ̃ᵢ`, `d' = R(ω̃ᵢ)·d`, with Rodrigues' `R(ω)·d = d + A·ω×d + B·ω×(ω×d)`,
//! `A = sin θ/θ`, `B = (1 − cos θ)/θ² = ½·(sin(θ/2)/(θ/2))²`, `θ = |ω|`,
//!
//! in world axes (a rotation about the camera centre does not move it, so rotation and
//! translation do not trade off as they do for a rotation about the world origin).
//!
//! **The gauge.** A radiance field and all of its cameras may move together without changing
//! a training pixel, and held-out views keep the poses they were given: a drift of the whole
//! rig would shift the scene away from them (what nerfstudio's users report as refinement
//! "making results worse"). So the corrections used are mean-free, `ω̃ᵢ = ωᵢ − mean ω`,
//! `τ̃ᵢ = τᵢ − mean τ`: the rig's mean pose is the one the capture gave, and only the cameras'
//! disagreement with one another is corrected. Held-out views are scored with their poses as
//! given (no test-time alignment), so a score is comparable with and without refinement.

use burn::module::Param;
use burn::prelude::*;
use nerf_data::RayBatchCpu;
use nerf_data::alignment::{axis_angle, mat_vec};

use crate::ops::chunked_select::select_rows;

/// `[images, 6]` corrections: `ω` (columns 0–2), `τ` (3–5).
#[derive(Module, Debug)]
pub struct PoseCorrections {
    pub corrections: Param<Tensor<2>>,
}

/// `a × b` row by row.
///
/// # Shapes
/// - `a`, `b`: `[n, 3]`; returns `[n, 3]`
pub fn cross_rows(a: Tensor<2>, b: Tensor<2>) -> Tensor<2> {
    let c = |t: &Tensor<2>, k: usize| t.clone().narrow(1, k, 1);
    Tensor::cat(
        vec![
            c(&a, 1) * c(&b, 2) - c(&a, 2) * c(&b, 1),
            c(&a, 2) * c(&b, 0) - c(&a, 0) * c(&b, 2),
            c(&a, 0) * c(&b, 1) - c(&a, 1) * c(&b, 0),
        ],
        1,
    )
}

/// `R(ω)·d` on the host, in f64: the rotation by `|ω|` about `ω/|ω|` (nerf-data's Rodrigues
/// matrix, the module doc's formula written as a matrix).
pub fn rotate(w: [f64; 3], d: [f64; 3]) -> [f64; 3] {
    let theta = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
    if theta == 0.0 {
        return d;
    }
    mat_vec(axis_angle(w.map(|v| v / theta), theta), d)
}

/// `R(ω)·d` row by row, differentiable in `ω`.
///
/// # Shapes
/// - `w`, `d`: `[n, 3]`; returns `[n, 3]`
pub fn rotate_rows(w: Tensor<2>, d: Tensor<2>) -> Tensor<2> {
    // θ from θ² + ε: finite (and its gradient 0) at ω = 0, where every correction starts.
    let theta = (w.clone().powf_scalar(2.0).sum_dim(1) + 1e-24).sqrt(); // [n, 1]
    let a = theta.clone().sin() / theta.clone();
    let half = theta / 2.0;
    let b = (half.clone().sin() / half).powf_scalar(2.0) * 0.5;
    let wd = cross_rows(w.clone(), d.clone());
    let wwd = cross_rows(w, wd.clone());
    d + wd * a + wwd * b
}

impl PoseCorrections {
    /// Zero corrections for `images` training images.
    pub fn new(images: usize, device: &Device) -> Self {
        Self { corrections: Param::from_tensor(Tensor::zeros([images.max(1), 6], device)) }
    }

    /// Training images corrected.
    pub fn images(&self) -> usize {
        self.corrections.val().dims()[0]
    }

    /// The corrections used: mean-free (the module doc's gauge), `[images, 6]`.
    pub fn effective(&self) -> Tensor<2> {
        let c = self.corrections.val();
        c.clone() - c.mean_dim(0)
    }

    /// [`effective`](Self::effective) on the host, one `[ω, τ]` per image.
    pub fn effective_host(&self) -> Vec<[f64; 6]> {
        let v: Vec<f32> = self.effective().into_data().convert::<f32>().iter::<f32>().collect();
        v.chunks_exact(6).map(|c| std::array::from_fn(|k| f64::from(c[k]))).collect()
    }

    /// One image's correction `[ω, τ]` (of [`effective_host`](Self::effective_host)) as its
    /// rotation in degrees and its translation's length.
    pub fn magnitude(c: &[f64; 6]) -> (f64, f64) {
        let norm = |v: &[f64]| v.iter().map(|x| x * x).sum::<f64>().sqrt();
        (norm(&c[..3]).to_degrees(), norm(&c[3..]))
    }

    /// `rays` with each ray's origin and direction corrected by its image's correction, on the
    /// host: what the marcher walks. Rays whose image has no correction are left as they are.
    pub fn correct_host(&self, rays: &RayBatchCpu) -> RayBatchCpu {
        let c = self.effective_host();
        let mut out = rays.clone();
        for (r, &image) in rays.image.iter().enumerate() {
            let Some(c) = c.get(image as usize) else { continue };
            let o = &mut out.origins[r * 3..r * 3 + 3];
            for k in 0..3 {
                o[k] = (f64::from(o[k]) + c[3 + k]) as f32;
            }
            let d = &rays.directions[r * 3..r * 3 + 3];
            let d = rotate([c[0], c[1], c[2]], [f64::from(d[0]), f64::from(d[1]), f64::from(d[2])]);
            for k in 0..3 {
                out.directions[r * 3 + k] = d[k] as f32;
            }
        }
        out
    }

    /// The corrected origins and directions of rays of `images` (one per ray), differentiable
    /// in the corrections.
    ///
    /// # Shapes
    /// - `origins`, `directions`: `[n, 3]`; returns two `[n, 3]`
    pub fn correct_rows(&self, origins: Tensor<2>, directions: Tensor<2>, images: &[i32]) -> (Tensor<2>, Tensor<2>) {
        let per_ray = select_rows(self.effective(), images); // [n, 6]
        let w = per_ray.clone().narrow(1, 0, 3);
        let t = per_ray.narrow(1, 3, 3);
        (origins + t, rotate_rows(w, directions))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: [f64; 3], b: [f64; 3], tol: f64) -> bool {
        (0..3).all(|k| (a[k] - b[k]).abs() < tol)
    }

    #[test]
    fn rodrigues_rotates_as_the_closed_form_says_on_host_and_device() {
        // 90° about z takes x to y; about any axis, the axis stays and lengths are kept.
        let q = std::f64::consts::FRAC_PI_2;
        assert!(close(rotate([0.0, 0.0, q], [1.0, 0.0, 0.0]), [0.0, 1.0, 0.0], 1e-12));
        assert!(close(rotate([0.0; 3], [0.3, -0.2, 0.9]), [0.3, -0.2, 0.9], 1e-15));
        let w = [0.2, -0.4, 0.1];
        assert!(close(rotate(w, w), w, 1e-12));
        let d = [0.7, 0.1, -0.5];
        let r = rotate(w, d);
        let len = |v: [f64; 3]| (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        assert!((len(r) - len(d)).abs() < 1e-12);
        // The tensor form agrees with the host's.
        let device = Device::flex();
        let wt = Tensor::<2>::from_data(TensorData::new(vec![0.2f32, -0.4, 0.1, 0.0, 0.0, 0.0], [2, 3]), &device);
        let dt = Tensor::<2>::from_data(TensorData::new(vec![0.7f32, 0.1, -0.5, 0.7, 0.1, -0.5], [2, 3]), &device);
        let got: Vec<f32> = rotate_rows(wt, dt).into_data().iter::<f32>().collect();
        for k in 0..3 {
            assert!((f64::from(got[k]) - r[k]).abs() < 1e-6);
            assert!((f64::from(got[3 + k]) - d[k]).abs() < 1e-7);
        }
    }

    #[test]
    fn the_corrections_used_are_mean_free_and_move_rays_about_their_origin() {
        let device = Device::flex();
        let values = vec![0.02f32, 0.0, 0.0, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, -0.1, 0.2, 0.0];
        let p = PoseCorrections {
            corrections: Param::from_tensor(Tensor::from_data(TensorData::new(values, [2, 6]), &device)),
        };
        let e = p.effective_host();
        for k in 0..6 {
            assert!((e[0][k] + e[1][k]).abs() < 1e-7, "not mean-free");
        }
        assert!((e[0][3] - 0.1).abs() < 1e-6 && (e[0][0] - 0.01).abs() < 1e-7);
        let rays = RayBatchCpu {
            origins: vec![1.0, 2.0, 3.0],
            directions: vec![0.0, 1.0, 0.0],
            near: vec![0.0],
            far: vec![1.0],
            colors: vec![0.0; 3],
            background: vec![0.0; 3],
            image: vec![0],
        };
        let c = p.correct_host(&rays);
        assert!(close(
            c.origins.iter().map(|v| f64::from(*v)).collect::<Vec<_>>().try_into().unwrap(),
            [1.1, 1.9, 3.0],
            1e-6
        ));
        let expect = rotate([0.01, 0.0, 0.0], [0.0, 1.0, 0.0]);
        assert!((f64::from(c.directions[2]) - expect[2]).abs() < 1e-7 && expect[2] > 0.0099);
        let m = [PoseCorrections::magnitude(&e[0])];
        assert!((m[0].0 - 0.01f64.to_degrees()).abs() < 1e-5 && (m[0].1 - (0.02f64).sqrt() * 1.0).abs() < 1e-6);
    }
}
