//! mip-NeRF 360's distortion loss (Barron et al. 2022, eq. 15), in its O(n) form (eq. 16).
//!
//! For one ray's compositing weights `wᵢ` on intervals with midpoints `mᵢ` and widths `Δᵢ`
//! (in a normalised ray distance `s`, ascending),
//!
//! `L = Σᵢ Σⱼ wᵢwⱼ |mᵢ − mⱼ| + ⅓ Σᵢ wᵢ² Δᵢ`.
//!
//! The first term is the expected distance between two points drawn from the ray's weight
//! distribution, the second the same within one interval: `L` is small when the weights sit
//! in one short run (a surface) and large when they are spread along the ray (fog, floaters
//! in front of a surface). With the samples sorted, `Σᵢ Σⱼ = 2 Σᵢ wᵢ (mᵢ·W_{<i} − (wm)_{<i})`
//! with the exclusive prefix sums `W_{<i} = Σ_{j<i} wⱼ` and `(wm)_{<i} = Σ_{j<i} wⱼmⱼ`: one
//! pass, no `n²` table. The ray distance is the marcher's `s` (`models/ngp/ray_marcher.rs`:
//! world distance on a bounded ray, contracted distance on an unbounded one, so far samples
//! are not weighted by their world length), divided by the model box's diagonal, the role
//! mip-NeRF 360's normalised `s ∈ [0, 1]` plays.

use burn::prelude::*;

use crate::render::packed::PaddedLayout;
use crate::render::volume::compositing_weights;

/// The distortion loss of each ray, mean over the rays.
///
/// # Shapes
/// - `weights`, `mid`, `width`: `[rays, samples]` (padding: weight 0, anything else) → `[1]`
pub fn distortion_loss(weights: Tensor<2>, mid: Tensor<2>, width: Tensor<2>) -> Tensor<1> {
    let wm = weights.clone() * mid.clone();
    let w_before = weights.clone().cumsum(1) - weights.clone();
    let wm_before = wm.clone().cumsum(1) - wm;
    let inter = (weights.clone() * (mid * w_before - wm_before)).sum_dim(1) * 2.0;
    let intra = (weights.clone() * weights * width).sum_dim(1) / 3.0;
    (inter + intra).mean()
}

/// The distortion loss of packed samples (`ray_start[r]..ray_start[r+1]` are ray `r`'s):
/// their weights from `sigma` `[samples]` and the world lengths `delta`, their ray distances
/// `s` and widths `ds` divided by `scale`; mean over the rays, `[1]`.
pub fn packed_distortion(
    sigma: Tensor<1>,
    ray_start: &[usize],
    delta: &[f32],
    s: &[f32],
    ds: &[f32],
    scale: f32,
) -> Tensor<1> {
    let device = sigma.device();
    let world = PaddedLayout::new(ray_start, s, delta, &device);
    let weights = compositing_weights(world.scalar(sigma), world.delta.clone());
    let width = world.pad_host(ds, &device);
    let inv = 1.0 / scale.max(1e-12);
    distortion_loss(weights, world.t * inv, width * inv)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nerf_data::Rng;

    fn t2(v: Vec<f32>, rows: usize, cols: usize) -> Tensor<2> {
        Tensor::from_data(TensorData::new(v, [rows, cols]), &Device::flex())
    }

    fn value(t: Tensor<1>) -> f32 {
        t.into_data().convert::<f32>().iter::<f32>().collect::<Vec<f32>>()[0]
    }

    /// The definition: the double sum, term by term.
    fn brute(w: &[f32], m: &[f32], d: &[f32]) -> f64 {
        let mut l = 0.0f64;
        for i in 0..w.len() {
            for j in 0..w.len() {
                l += f64::from(w[i] * w[j] * (m[i] - m[j]).abs());
            }
            l += f64::from(w[i] * w[i] * d[i]) / 3.0;
        }
        l
    }

    #[test]
    fn the_one_pass_form_is_the_double_sum() {
        let mut rng = Rng::new(3, 1);
        let (rays, n) = (5, 9);
        let (mut w, mut m, mut d) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..rays {
            let mut s = 0.0f32;
            for _ in 0..n {
                let width = rng.uniform_in(0.01, 0.2) as f32;
                m.push(s + 0.5 * width);
                d.push(width);
                w.push(rng.uniform_in(0.0, 0.2) as f32);
                s += width + rng.uniform_in(0.0, 0.3) as f32; // gaps: skipped cells
            }
        }
        let want: f64 =
            (0..rays).map(|r| brute(&w[r * n..][..n], &m[r * n..][..n], &d[r * n..][..n])).sum::<f64>() / rays as f64;
        let got = value(distortion_loss(t2(w, rays, n), t2(m, rays, n), t2(d, rays, n)));
        assert!((f64::from(got) - want).abs() < 1e-5 * want.max(1e-3), "{got} vs {want}");
    }

    #[test]
    fn a_surface_costs_less_than_fog() {
        // The same total weight (0.9) in one interval of width 0.01, or spread over ten
        // intervals across the ray: ⅓·0.81·0.01 = 0.0027 against the spread double sum.
        let one = value(distortion_loss(t2(vec![0.9], 1, 1), t2(vec![0.5], 1, 1), t2(vec![0.01], 1, 1)));
        assert!((one - 0.0027).abs() < 1e-6, "{one}");
        let m: Vec<f32> = (0..10).map(|i| 0.05 + 0.1 * i as f32).collect();
        let fog = value(distortion_loss(t2(vec![0.09; 10], 1, 10), t2(m.clone(), 1, 10), t2(vec![0.1; 10], 1, 10)));
        assert!((f64::from(fog) - brute(&[0.09; 10], &m, &[0.1; 10])).abs() < 1e-6);
        assert!(fog > 50.0 * one, "{fog} vs {one}");
    }

    #[test]
    fn packed_samples_give_the_padded_loss_and_its_gradient() {
        // Two rays of 3 and 1 samples (and an empty one): the packed loss is the mean of the
        // rays' losses, its gradient in σ matches central finite differences.
        let device = Device::flex().autodiff();
        let ray_start = [0, 3, 4, 4];
        let delta = [0.5, 0.5, 0.5, 2.0];
        let (s, ds) = ([0.25, 0.75, 1.5, 3.0], [0.5, 0.5, 0.5, 1.0]);
        let sigma = [0.8f32, 2.0, 0.3, 1.5];
        let loss = |sig: &[f32]| {
            let t = Tensor::<1>::from_data(TensorData::new(sig.to_vec(), [4]), &Device::flex());
            f64::from(value(packed_distortion(t, &ray_start, &delta, &s, &ds, 2.0)))
        };
        let x = Tensor::<1>::from_data(TensorData::new(sigma.to_vec(), [4]), &device).require_grad();
        let l = packed_distortion(x.clone(), &ray_start, &delta, &s, &ds, 2.0);
        let grads = l.backward();
        let g = x.grad(&grads).expect("grad").into_data().convert::<f32>().iter::<f32>().collect::<Vec<f32>>();
        for i in 0..4 {
            let (mut a, mut b) = (sigma, sigma);
            a[i] += 1e-3;
            b[i] -= 1e-3;
            let fd = (loss(&a) - loss(&b)) / 2e-3;
            assert!((f64::from(g[i]) - fd).abs() < 2e-3 * fd.abs().max(1e-2), "σ{i}: {} vs {fd}", g[i]);
        }
        // The value: each ray's loss from its weights, over 3 rays (the empty one adds 0).
        let w = |sig: &[f32], d: &[f32]| {
            let mut t = 1.0f32;
            sig.iter()
                .zip(d)
                .map(|(s, d)| {
                    let a = 1.0 - (-s * d).exp();
                    let w = t * a;
                    t *= 1.0 - a;
                    w
                })
                .collect::<Vec<f32>>()
        };
        let r0 = brute(&w(&sigma[..3], &delta[..3]), &[0.125, 0.375, 0.75], &[0.25, 0.25, 0.25]);
        let r1 = brute(&w(&sigma[3..], &delta[3..]), &[1.5], &[0.5]);
        let want = (r0 + r1) / 3.0;
        assert!((loss(&sigma) - want).abs() < 1e-6, "{} vs {want}", loss(&sigma));
    }
}
