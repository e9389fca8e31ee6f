//! Scene contraction for unbounded scenes (mip-NeRF 360, Barron et al. 2022, eq. 10), in the
//! L∞ form nerfstudio's nerfacto uses, so that the contracted space is a box the hash grid and
//! the occupancy grid cover cell for cell.
//!
//! With `y = (x − c) / h` the world point in units of the inner box (centre `c`, half extents
//! `h`, per axis), `contract(y) = y` where `‖y‖∞ ≤ 1`, else `(2 − 1/‖y‖∞) · y/‖y‖∞`: the inner box
//! is kept as it is and all of the world beyond it is mapped into the shell
//! `1 < ‖y‖∞ < 2`. Field positions are `c + h · contract(y)`, so the model's box (the
//! `model.ngp.aabb`, the scene's box by default) is the contracted space and its inner half, by
//! extent, is the world unchanged.
//!
//! The marcher steps uniformly in contracted space: a world step `step · max(1, ‖y‖∞²)`
//! (along the radius, `d contract / d‖y‖ = 1/‖y‖²`), which is mip-NeRF 360's sampling linear in
//! disparity beyond the inner box; a ray ends where its contracted point is within one step of
//! the outer boundary, `‖y‖∞ ≥ h_min / step`.

use burn::prelude::*;
use nerf_data::Aabb;

/// The contraction of a model whose box (the contracted space) is `outer`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SceneContraction {
    /// Centre of the boxes.
    pub centre: [f32; 3],
    /// Half extents of the inner box (half of the outer box's).
    pub half: [f32; 3],
}

impl SceneContraction {
    /// The contraction into `outer`: the inner box is its centre half.
    pub fn new(outer: &Aabb) -> Self {
        let centre = outer.centre();
        let half = std::array::from_fn(|a| (0.25 * (outer.max[a] - outer.min[a])).max(1e-6));
        Self { centre, half }
    }

    /// `‖y‖∞` of world point `p`: ≤ 1 inside the inner box.
    pub fn norm(&self, p: [f32; 3]) -> f32 {
        (0..3).map(|a| ((p[a] - self.centre[a]) / self.half[a]).abs()).fold(0.0, f32::max)
    }

    /// The field position (in the outer box) of world point `p`.
    pub fn contract(&self, p: [f32; 3]) -> [f32; 3] {
        let n = self.norm(p);
        let scale = if n <= 1.0 { 1.0 } else { (2.0 - 1.0 / n) / n };
        std::array::from_fn(|a| self.centre[a] + (p[a] - self.centre[a]) * scale)
    }

    /// The world point whose field position is `q` (the inverse of
    /// [`contract`](Self::contract)); points on or past the outer boundary (‖·‖∞ ≥ 2, the
    /// world's infinity) come back at ‖y‖∞ = 10⁴.
    pub fn uncontract(&self, q: [f32; 3]) -> [f32; 3] {
        let m = self.norm(q);
        if m <= 1.0 {
            return q;
        }
        // y = s·q with ‖y‖ = 1/(2 − m): s = 1/(m(2 − m)).
        let m = m.min(2.0 - 1e-4);
        let scale = 1.0 / (m * (2.0 - m));
        std::array::from_fn(|a| self.centre[a] + (q[a] - self.centre[a]) * scale)
    }

    /// [`contract`](Self::contract) row by row on tensors, differentiable in `p` (pose
    /// refinement moves world points: `models/camera_opt`). `n' = max(n, 1)` keeps the inner
    /// box the identity (`s(1) = 1`, and no gradient through the clamp there).
    ///
    /// # Shapes
    /// - `p`: `[n, 3]`; returns `[n, 3]`
    pub fn contract_rows(&self, p: Tensor<2>) -> Tensor<2> {
        let device = p.device();
        let row = |v: [f32; 3]| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [1, 3]), &device);
        let (centre, half) = (row(self.centre), row(self.half));
        let offset = p - centre.clone();
        let n = (offset.clone() / half).abs().max_dim(1).clamp_min(1.0); // [n, 1]
        let s = (n.clone().recip().neg() + 2.0) / n;
        centre + offset * s
    }

    /// The world step at `p` for a contracted step of `step` (see the module doc).
    pub fn world_step(&self, p: [f32; 3], step: f32) -> f32 {
        step * self.norm(p).max(1.0).powi(2)
    }

    /// `‖y‖∞` past which a ray stops: one contracted step from the outer boundary.
    pub fn end_norm(&self, step: f32) -> f32 {
        let h = self.half.iter().copied().fold(f32::INFINITY, f32::min);
        (h / step.max(1e-6)).max(2.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn c() -> SceneContraction {
        SceneContraction::new(&Aabb { min: [-4.0, -2.0, 0.0], max: [4.0, 2.0, 4.0] })
    }

    #[test]
    fn uncontract_inverts_contract() {
        let c = c();
        for p in [[0.3f32, -0.2, 0.1], [5.0, 1.0, -2.0], [-40.0, 3.0, 7.0], [0.0, 900.0, 0.0]] {
            let back = c.uncontract(c.contract(p));
            let err = (0..3).map(|a| (back[a] - p[a]).abs()).fold(0.0, f32::max);
            let size = p.iter().map(|v| v.abs()).fold(1.0, f32::max);
            assert!(err < 1e-4 * size * size.max(1.0), "{p:?} -> {back:?}");
        }
    }

    #[test]
    fn the_inner_box_is_kept_and_the_world_beyond_it_fills_the_outer_shell() {
        let c = c();
        assert_eq!((c.centre, c.half), ([0.0, 0.0, 2.0], [2.0, 1.0, 1.0]));
        // Inside the inner box (‖y‖∞ ≤ 1): the identity, bit for bit.
        for p in [[0.3, -0.9, 2.5], [2.0, 1.0, 3.0], [-1.0, 0.2, 1.0]] {
            assert_eq!(c.contract(p), p);
        }
        // Beyond it: (2 − 1/n)·y/n. y = (4, 0.5, 0) has n = 4: scale 1.75/4.
        let q = c.contract([8.0, 0.5, 2.0]);
        for (got, want) in q.iter().zip([8.0 * 1.75 / 4.0, 0.5 * 1.75 / 4.0, 2.0]) {
            assert!((got - want).abs() < 1e-6, "{q:?}");
        }
        // Far away: just inside the outer box, never past it; continuous at the inner boundary.
        let far = c.contract([1e7, -3e6, 2.0]);
        assert!(far[0] < 4.0 && far[0] > 3.999 && far[1] > -2.0, "{far:?}");
        let (a, b) = (c.contract([2.0, 0.0, 2.0]), c.contract([2.0 + 1e-4, 0.0, 2.0]));
        assert!((a[0] - b[0]).abs() < 2e-4);
    }

    #[test]
    fn the_tensor_contraction_is_the_host_one_and_its_gradient_the_finite_difference() {
        let c = c();
        let points = [[0.3f32, -0.5, 2.5], [8.0, 0.5, 2.0], [-3.0, 4.0, 1.0], [1.0, -0.5, 9.0]];
        let device = burn::prelude::Device::flex().autodiff();
        let flat: Vec<f32> = points.iter().flatten().copied().collect();
        let p = Tensor::<2>::from_data(TensorData::new(flat, [4, 3]), &device).require_grad();
        let out = c.contract_rows(p.clone());
        let values: Vec<f32> = out.clone().into_data().iter::<f32>().collect();
        let weights = [0.3f32, -1.0, 0.7];
        let w = Tensor::<2>::from_data(TensorData::new(weights.repeat(4), [4, 3]), &device);
        let grads = (out * w).sum().backward();
        let g: Vec<f32> = p.grad(&grads).expect("grad").into_data().iter::<f32>().collect();
        let objective = |q: [f32; 3]| -> f32 { c.contract(q).iter().zip(weights).map(|(a, b)| a * b).sum() };
        for (i, q) in points.iter().enumerate() {
            let host = c.contract(*q);
            for a in 0..3 {
                assert!((values[i * 3 + a] - host[a]).abs() < 1e-5, "{q:?}");
                let h = 1e-3f32;
                let (mut lo, mut hi) = (*q, *q);
                lo[a] -= h;
                hi[a] += h;
                let fd = (objective(hi) - objective(lo)) / (2.0 * h);
                assert!((fd - g[i * 3 + a]).abs() < 2e-3, "{q:?} axis {a}: {fd} vs {}", g[i * 3 + a]);
            }
        }
    }

    #[test]
    fn steps_grow_with_the_square_of_the_distance_and_end_near_the_boundary() {
        let c = c();
        assert_eq!(c.world_step([0.5, 0.0, 2.0], 0.01), 0.01);
        assert!((c.world_step([6.0, 0.0, 2.0], 0.01) - 0.09).abs() < 1e-6);
        // Half extents ≥ 1, step 0.01: rays end at ‖y‖∞ = 100, contracted 2 − 1/100.
        assert_eq!(c.end_norm(0.01), 100.0);
    }
}
