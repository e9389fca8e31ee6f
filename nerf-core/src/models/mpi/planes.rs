//! The multiplane image itself: `D` RGBA textures, one per plane of an [`MpiGeometry`], stored
//! as logits (colour and alpha go through sigmoids). [`Mpi::sample`] reads them where rays meet
//! the planes by bilinear interpolation of the *activated* texels, with transparent black
//! outside each texture; gradients flow to the four texels of every hit.
//!
//! The farthest plane is opaque when `opaque_back` is set (its alpha is 1 inside the texture, as
//! in LLFF's MPIs), so a view never looks through the whole stack inside the texture.

use burn::module::Param;
use burn::prelude::*;

use crate::models::mpi::geometry::{MpiGeometry, PlaneSamples};
use crate::ops::chunked_select::select_rows;

/// `D` RGBA planes.
///
/// One parameter per plane: a batch reads each plane with one `select` of `4·rays` rows (one
/// chunk of `SELECT_CHUNK` up to 16 383 rays), whose backward fills only that plane's
/// gradient. (Measured over 20 steps on fern, 32 planes: 5 495 rays/s against 6 922 for one
/// parameter for the whole stack, a short and noisy measurement; the bench's 5-minute fit ran
/// at 14 306. Both layouts render the same; this one was kept.)
#[derive(Module, Debug)]
pub struct Mpi {
    /// Plane `k` (nearest first): `[H · W, 4]` logits, texel `(i, j)` at row `i·W + j`: RGB
    /// then alpha.
    pub planes: Vec<Param<Tensor<2>>>,
    #[module(skip)]
    pub geometry: MpiGeometry,
    #[module(skip)]
    pub opaque_back: bool,
}

/// Colours and alphas where rays meet the planes.
#[derive(Debug, Clone)]
pub struct MpiSamples {
    /// `[rays, planes, 3]`
    pub rgb: Tensor<3>,
    /// `[rays, planes]`
    pub alpha: Tensor<2>,
    /// `[rays, planes]` ray parameter of each hit, ascending.
    pub t: Tensor<2>,
    /// `[rays, 1]` `|d|`.
    pub ray_norm: Tensor<2>,
    /// The mean absolute difference between neighbouring texels (RGBA, activated) over the
    /// 2×2 neighbourhoods the rays read that lie fully inside a texture (0 when none do): a
    /// stochastic total variation.
    pub total_variation: Tensor<1>,
}

/// `ln(p / (1 − p))`.
pub fn logit(p: f64) -> f64 {
    let p = p.clamp(1e-6, 1.0 - 1e-6);
    (p / (1.0 - p)).ln()
}

impl Mpi {
    /// An MPI whose planes all have colour `color` and alphas `α_k = 1/(D − k)`: every plane
    /// then gets the same compositing weight `1/D` along a reference ray (no depth preferred).
    pub fn new(geometry: MpiGeometry, opaque_back: bool, color: [f32; 3], device: &Device) -> Self {
        let (d, texels_per_plane) = (geometry.planes(), geometry.width * geometry.height);
        let mut values = Vec::with_capacity(geometry.texels() * 4);
        let c = color.map(|v| logit(f64::from(v)) as f32);
        for k in 0..d {
            let a = logit(1.0 / (d - k) as f64) as f32;
            for _ in 0..texels_per_plane {
                values.extend_from_slice(&[c[0], c[1], c[2], a]);
            }
        }
        Self::from_logits(geometry, opaque_back, values, device)
    }

    /// An MPI with the given logits `[D·H·W·4]` (plane `k`'s texel `(i, j)` at row
    /// `(k·H + i)·W + j`).
    pub fn from_logits(geometry: MpiGeometry, opaque_back: bool, logits: Vec<f32>, device: &Device) -> Self {
        let rows = geometry.width * geometry.height;
        assert_eq!(
            logits.len(),
            geometry.texels() * 4,
            "an MPI of {} texels needs {} logits",
            geometry.texels(),
            geometry.texels() * 4
        );
        let planes = logits
            .chunks(rows * 4)
            .map(|p| Param::from_tensor(Tensor::from_data(TensorData::new(p.to_vec(), [rows, 4]), device)))
            .collect();
        Self { planes, geometry, opaque_back }
    }

    /// The device of the planes.
    pub fn device(&self) -> Device {
        self.planes[0].device()
    }

    /// Reads the planes at the hits `s` (the four corners' logits, then the sigmoids: the same
    /// as activating every texel first, at a fraction of the cost).
    pub fn sample(&self, s: &PlaneSamples) -> MpiSamples {
        let parts = self
            .planes
            .iter()
            .enumerate()
            .map(|(k, p)| select_rows(p.val(), &s.plane_corners(k)).reshape([s.rays, 1, 4, 4]))
            .collect();
        let raw = Tensor::<4>::cat(parts, 1).reshape([s.rays * s.planes * 4, 4]); // [rays·planes·4, 4]
        read_corners(burn::tensor::activation::sigmoid(raw), s, self.opaque_back)
    }
}

/// Reads activated RGBA planes `rgba` (`[D·H·W, 4]`, plane `k`'s texel `(i, j)` at row
/// `(k·H + i)·W + j`, values in [0, 1]) at the hits `s`: how a predicted MPI (the stereo
/// network's) is rendered.
pub fn sample_planes(rgba: Tensor<2>, s: &PlaneSamples, opaque_back: bool, texels_per_plane: usize) -> MpiSamples {
    let rows: Vec<i32> =
        s.corners.iter().enumerate().map(|(i, &c)| ((i / 4) % s.planes * texels_per_plane) as i32 + c).collect();
    read_corners(select_rows(rgba, &rows), s, opaque_back)
}

/// Bilinear reads from the activated corner texels `act` (`[rays·planes·4, 4]`).
fn read_corners(mut act: Tensor<2>, s: &PlaneSamples, opaque_back: bool) -> MpiSamples {
    let device = act.device();
    let (n, d) = (s.rays, s.planes);
    let rows = n * d * 4;
    if opaque_back && d > 0 {
        // Alpha 1 on the back plane's texels: a·(1 − m) + m with m = 1 on its corners.
        let mask: Vec<f32> = (0..rows).map(|i| if (i / 4) % d == d - 1 { 1.0 } else { 0.0 }).collect();
        let m = Tensor::<2>::from_data(TensorData::new(mask, [rows, 1]), &device);
        let alpha = act.clone().narrow(1, 3, 1);
        let alpha = alpha * (-m.clone() + 1.0) + m;
        act = Tensor::cat(vec![act.narrow(1, 0, 3), alpha], 1);
    }
    let w = Tensor::<2>::from_data(TensorData::new(s.weights.clone(), [rows, 1]), &device);
    let rgba = (act.clone() * w).reshape([n * d, 4, 4]).sum_dim(1).reshape([n, d, 4]); // [rays, planes, 4]
    let rgb = rgba.clone().narrow(2, 0, 3);
    let alpha = rgba.narrow(2, 3, 1).reshape([n, d]);
    let t = Tensor::<2>::from_data(TensorData::new(s.t.clone(), [n, d]), &device);
    let ray_norm = Tensor::<2>::from_data(TensorData::new(s.ray_norm.clone(), [n, 1]), &device);
    MpiSamples { rgb, alpha, t, ray_norm, total_variation: total_variation(act, s) }
}

/// Corners `c = 0..4` of a hit are `(i0, j0), (i0, j0+1), (i0+1, j0), (i0+1, j0+1)`: the four
/// neighbour pairs are (0,1), (2,3) horizontally and (0,2), (1,3) vertically.
fn total_variation(act: Tensor<2>, s: &PlaneSamples) -> Tensor<1> {
    let device = act.device();
    let hits = s.rays * s.planes;
    let full: Vec<f32> = (0..hits).map(|h| if s.inside[h * 4] { 1.0 } else { 0.0 }).collect();
    let count: f32 = full.iter().sum();
    if count == 0.0 {
        return Tensor::zeros([1], &device);
    }
    let c = act.reshape([hits, 4, 4]);
    let corner = |i: usize| c.clone().narrow(1, i, 1).reshape([hits, 4]);
    let pairs = [(0, 1), (2, 3), (0, 2), (1, 3)];
    // [hits, 4]
    let diff = pairs.iter().map(|&(a, b)| (corner(a) - corner(b)).abs()).reduce(|x, y| x + y).expect("four pairs");
    let mask = Tensor::<2>::from_data(TensorData::new(full, [hits, 1]), &device);
    (diff * mask).sum().reshape([1]) / (count * 16.0)
}
