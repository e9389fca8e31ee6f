//! Camera pose refinement while fitting (`[train.pose]`): [`pose_corrections`] holds the
//! per-image corrections and how they move rays; this module's tests pin how their gradient
//! reaches the field.
//!
//! The ngp model marches rays on the host: with corrections, it marches the corrected rays
//! (their current values), then rebuilds the kept samples as tensors from the corrections,
//! `P = o'(τ) + t·d'(ω)` ([`PoseCorrections::correct_rows`]; contracted as tensors in an
//! unbounded scene), and encodes those. The fused hash encoding gives tracked positions their
//! gradient `Jᵀ·∂L/∂features` (`kernels::hash_encode::encode_position_grad_host`: one pass over
//! the corners, the Jacobian never stored), so the loss reaches `ω` and `τ` through every
//! sample. The view directions' spherical harmonics are taken of the corrected directions
//! without a gradient (the positions carry the rotation's signal; the view-dependent part of
//! these fields is small).

pub mod pose_corrections;

pub use pose_corrections::PoseCorrections;

#[cfg(test)]
mod tests {
    use burn::module::Param;
    use burn::prelude::*;

    use super::*;
    use crate::encoding::{HashEncodingConfig, SpatialPoints};
    use crate::kernels::hash_encode::{encode_host, encode_position_grad_host};
    use nerf_data::Rng;

    fn encoding() -> crate::encoding::HashEncoding {
        HashEncodingConfig::new()
            .with_levels(4)
            .with_base_resolution(4)
            .with_finest_resolution(32)
            .with_log2_table(10)
            .init(&Device::flex().autodiff())
    }

    /// Whether `p` and `q` lie in the same cell of every level (the blend is linear between).
    fn same_cells(g: &crate::encoding::HashGeometry, p: [f32; 3], q: [f32; 3]) -> bool {
        (0..g.levels.len()).all(|l| g.corners(l, g.normalise(p)).0 == g.corners(l, g.normalise(q)).0)
    }

    #[test]
    fn the_position_gradient_is_the_finite_difference_of_the_encoding() {
        let e = encoding();
        let g = e.geometry();
        let table: Vec<f32> = e.table.val().into_data().iter::<f32>().collect();
        let mut rng = Rng::new(3, 1);
        let h = 1e-3f32;
        let mut checked = 0;
        for _ in 0..200 {
            let p: [f32; 3] = std::array::from_fn(|_| rng.uniform_in(-0.9, 0.9) as f32);
            let weights: Vec<f32> =
                (0..g.levels.len() * g.features).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect();
            let grad = encode_position_grad_host(&g, &table, &p, &weights);
            let objective =
                |q: [f32; 3]| -> f32 { encode_host(&g, &table, &q).iter().zip(&weights).map(|(a, b)| a * b).sum() };
            for a in 0..3 {
                let (mut lo, mut hi) = (p, p);
                lo[a] -= h;
                hi[a] += h;
                if !same_cells(&g, lo, hi) {
                    continue;
                }
                let fd = (objective(hi) - objective(lo)) / (2.0 * h);
                assert!((fd - grad[a]).abs() < 2e-3 * (1.0 + fd.abs()), "axis {a}: {fd} vs {}", grad[a]);
                checked += 1;
            }
        }
        assert!(checked > 300, "only {checked} axes checked");
        // Outside the box the encoding is constant (clamped): no gradient on that axis.
        let w = vec![1.0; g.levels.len() * g.features];
        let grad = encode_position_grad_host(&g, &table, &[5.0, 0.1, -0.2], &w);
        assert!(grad[0] == 0.0 && grad[1] != 0.0, "{grad:?}");
    }

    #[test]
    fn the_pose_gradient_through_the_fused_encoding_is_the_finite_difference_of_the_features() {
        // Oracle: ∂/∂c of Σ g·enc(o'(c) + t·d'(c)) by central differences of the host encoding,
        // against autodiff through the corrections, the rebuilt positions and the fused kernel.
        let device = Device::flex().autodiff();
        let e = encoding();
        let g = e.geometry();
        let table: Vec<f32> = e.table.val().into_data().iter::<f32>().collect();
        let mut rng = Rng::new(9, 2);
        let n = 24;
        let origins: Vec<f32> = (0..n).flat_map(|_| [0.1f32, -0.2, 2.0]).collect();
        let directions: Vec<f32> =
            (0..n * 3).map(|i| if i % 3 == 2 { -1.0 } else { rng.uniform_in(-0.3, 0.3) as f32 }).collect();
        let t: Vec<f32> = (0..n).map(|_| rng.uniform_in(1.5, 2.5) as f32).collect();
        let weights: Vec<f32> =
            (0..n * g.levels.len() * g.features).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect();
        let base = [0.01f32, -0.02, 0.015, 0.02, 0.01, -0.01];
        let positions_for = |c: [f32; 6]| -> Vec<f32> {
            let w = [f64::from(c[0]), f64::from(c[1]), f64::from(c[2])];
            let mut out = Vec::with_capacity(n * 3);
            for r in 0..n {
                let d = &directions[r * 3..r * 3 + 3];
                let d = pose_corrections::rotate(w, [f64::from(d[0]), f64::from(d[1]), f64::from(d[2])]);
                out.extend((0..3).map(|k| origins[r * 3 + k] + c[3 + k] + t[r] * d[k] as f32));
            }
            out
        };
        let objective = |c: [f32; 6]| -> f64 {
            let f = encode_host(&g, &table, &positions_for(c));
            f.iter().zip(&weights).map(|(a, b)| f64::from(a * b)).sum()
        };
        // Two images, image 0 at 0 and image 1 at 2·base: image 1's mean-free correction is base.
        let mut values = vec![0.0f32; 6];
        values.extend(base.iter().map(|v| 2.0 * v));
        let p = PoseCorrections {
            corrections: Param::from_tensor(Tensor::from_data(TensorData::new(values, [2, 6]), &device)),
        };
        let o = Tensor::<2>::from_data(TensorData::new(origins.clone(), [n, 3]), &device);
        let d = Tensor::<2>::from_data(TensorData::new(directions.clone(), [n, 3]), &device);
        let (o2, d2) = p.correct_rows(o, d, &vec![1; n]);
        let tt = Tensor::<2>::from_data(TensorData::new(t.clone(), [n, 1]), &device);
        let positions = o2 + d2 * tt;
        let features = e.forward_points(&SpatialPoints::Positions { count: n, positions: Box::new(positions) });
        let w = Tensor::<2>::from_data(TensorData::new(weights.clone(), [n, weights.len() / n]), &device);
        let grads = (features * w).sum().backward();
        let grad: Vec<f32> = p.corrections.val().grad(&grads).expect("grad").into_data().iter::<f32>().collect();
        let h = 2e-4f32;
        let mut checked = 0;
        for k in 0..6 {
            let (mut lo, mut hi) = (base, base);
            lo[k] -= h;
            hi[k] += h;
            let (pl, ph) = (positions_for(lo), positions_for(hi));
            let crosses = (0..n).any(|r| {
                let at = |v: &Vec<f32>| [v[r * 3], v[r * 3 + 1], v[r * 3 + 2]];
                !same_cells(&g, at(&pl), at(&ph))
            });
            if crosses {
                continue;
            }
            let fd = (objective(hi) - objective(lo)) / f64::from(2.0 * h);
            // d(mean-free correction of image 1)/d(its parameter) = 1/2.
            let ad = 2.0 * f64::from(grad[6 + k]);
            assert!((fd - ad).abs() < 2e-2 * (1.0 + fd.abs()), "correction {k}: fd {fd}, autodiff {ad}");
            // Image 0's parameter moves the mean the other way.
            assert!((f64::from(grad[k]) + f64::from(grad[6 + k])).abs() < 1e-4 * (1.0 + fd.abs()));
            checked += 1;
        }
        assert!(checked >= 4, "only {checked} of 6 corrections checked");
    }
}
