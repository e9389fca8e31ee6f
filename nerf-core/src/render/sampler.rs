//! Ray samplers: stratified samples in `[near, far]` and hierarchical importance sampling.
//!
//! Random numbers come from the CPU [`Rng`] (seeded), uploaded as tensors, so a given seed
//! draws the same samples on every backend. At evaluation no randomness is used.

use burn::prelude::*;
use serde::{Deserialize, Serialize};

use nerf_data::Rng;

/// How stratified samples are spaced between `near` and `far`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum Spacing {
    /// Evenly in depth `t`.
    #[default]
    Depth,
    /// Evenly in disparity `1/t` (denser near the camera; needs `near > 0`).
    Disparity,
}

fn upload(values: Vec<f32>, shape: [usize; 2], device: &Device) -> Tensor<2> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// `samples` positions per ray in `[near, far]`: the bin edges of `samples` equal bins
/// (in depth or disparity) at evaluation (`rng = None`, so `near` and `far` themselves are
/// sampled, as in NeRF), or one uniform draw inside each bin in training (`Some(rng)`).
///
/// # Shapes
/// - `near`, `far`: `[rays, 1]` → `[rays, samples]`, ascending along each ray
pub fn stratified(
    near: Tensor<2>,
    far: Tensor<2>,
    samples: usize,
    spacing: Spacing,
    rng: Option<&mut Rng>,
) -> Tensor<2> {
    let [rays, _] = near.dims();
    let device = near.device();
    let denom = (samples.max(2) - 1) as f32;
    let u: Vec<f32> = (0..samples).map(|i| i as f32 / denom).collect();
    let u = upload(u, [1, samples], &device);
    let lerp = |a: Tensor<2>, b: Tensor<2>, s: Tensor<2>| a.clone() + (b - a) * s;
    let t = match spacing {
        Spacing::Depth => lerp(near, far, u),
        Spacing::Disparity => lerp(near.recip(), far.recip(), u).recip(),
    }; // [rays, samples]
    let Some(rng) = rng else { return t };
    if samples < 2 {
        return t;
    }
    // Jitter: one uniform sample in each interval between midpoints (NeRF's perturb).
    let mids = (t.clone().narrow(1, 1, samples - 1) + t.clone().narrow(1, 0, samples - 1)) * 0.5;
    let upper = Tensor::cat(vec![mids.clone(), t.clone().narrow(1, samples - 1, 1)], 1);
    let lower = Tensor::cat(vec![t.narrow(1, 0, 1), mids], 1);
    let jitter: Vec<f32> = (0..rays * samples).map(|_| rng.uniform() as f32).collect();
    lower.clone() + (upper - lower) * upload(jitter, [rays, samples], &device)
}

/// Inverse-CDF sampling of a piecewise-constant pdf (NeRF's `sample_pdf`, the fine pass).
///
/// `bins` are `[rays, B + 1]` ascending edges, `weights` `[rays, B]` non-negative (a small
/// constant is added so empty rays sample uniformly). With `rng = None` the quantiles are
/// evenly spaced in `[0, 1]` (deterministic), else uniform draws. Gradients do not flow into
/// the returned positions (they are detached).
///
/// # Shapes
/// → `[rays, samples]`, not sorted.
pub fn sample_pdf(bins: Tensor<2>, weights: Tensor<2>, samples: usize, rng: Option<&mut Rng>) -> Tensor<2> {
    let bins = bins.detach();
    let weights = weights.detach() + 1e-5;
    let [rays, nb] = weights.dims();
    let device = weights.device();
    let pdf = weights.clone() / weights.sum_dim(1); // [rays, B]
    let cdf = Tensor::cat(vec![Tensor::zeros([rays, 1], &device), pdf.cumsum(1)], 1); // [rays, B+1]
    let u: Vec<f32> = match rng {
        None => {
            let denom = (samples.max(2) - 1) as f32;
            (0..rays).flat_map(|_| (0..samples).map(move |i| i as f32 / denom)).collect()
        }
        Some(rng) => (0..rays * samples).map(|_| rng.uniform() as f32).collect(),
    };
    let u = upload(u, [rays, samples], &device); // [rays, samples]
    // searchsorted(cdf, u, right): inds = #{j : cdf[j] <= u}, by comparison and count.
    let edges = nb + 1;
    let le = cdf
        .clone()
        .unsqueeze_dim::<3>(1)
        .expand([rays, samples, edges])
        .lower_equal(u.clone().unsqueeze_dim::<3>(2).expand([rays, samples, edges]));
    let inds = le.int().sum_dim(2).reshape([rays, samples]);
    let below = (inds.clone() - 1).clamp(0, nb as i64);
    let above = inds.clamp(0, nb as i64);
    let cdf_lo = cdf.clone().gather(1, below.clone());
    let cdf_hi = cdf.gather(1, above.clone());
    let bin_lo = bins.clone().gather(1, below);
    let bin_hi = bins.gather(1, above);
    let span = cdf_hi - cdf_lo.clone();
    let span = span.clone().mask_fill(span.lower_elem(1e-5), 1.0);
    let frac = (u - cdf_lo) / span;
    (bin_lo.clone() + (bin_hi - bin_lo) * frac).detach()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dev() -> Device {
        Device::flex()
    }

    fn vals(t: Tensor<2>) -> Vec<f32> {
        t.into_data().convert::<f32>().iter::<f32>().collect()
    }

    #[test]
    fn stratified_eval_is_even_and_training_stays_in_its_bins() {
        let near = Tensor::<2>::from_data(TensorData::new(vec![2.0f32, 1.0], [2, 1]), &dev());
        let far = Tensor::<2>::from_data(TensorData::new(vec![6.0f32, 4.0], [2, 1]), &dev());
        let t = vals(stratified(near.clone(), far.clone(), 5, Spacing::Depth, None));
        assert_eq!(&t[..5], &[2.0, 3.0, 4.0, 5.0, 6.0]);
        let d = vals(stratified(near.clone(), far.clone(), 3, Spacing::Disparity, None));
        // 1/t evenly spaced between 1/2 and 1/6: 1/2, 1/3, 1/6.
        for (g, w) in d[..3].iter().zip([2.0, 3.0, 6.0]) {
            assert!((g - w).abs() < 1e-5, "{d:?}");
        }
        let mut rng = Rng::new(3, 0);
        let j = vals(stratified(near, far, 5, Spacing::Depth, Some(&mut rng)));
        let edges = [2.0, 2.5, 3.5, 4.5, 5.5, 6.0];
        for i in 0..5 {
            assert!(j[i] >= edges[i] && j[i] <= edges[i + 1], "{j:?}");
        }
        assert!(j[..5].windows(2).all(|w| w[0] <= w[1]));
    }

    #[test]
    fn inverse_cdf_reproduces_a_piecewise_constant_pdf() {
        // pdf on [0, 4] with bin masses 0.1, 0.6, 0.0, 0.3. Draw 64 rays × 256 samples
        // (16 384, fixed seed) and compare the histogram with the masses: the standard error
        // of a mass p is sqrt(p(1−p)/n) ≤ 0.004; the tolerance 0.015 is ~4 standard errors.
        let (rays, samples) = (64, 256);
        let masses = [0.1f32, 0.6, 0.0, 0.3];
        let bins = Tensor::<2>::from_data(
            TensorData::new((0..rays).flat_map(|_| [0.0f32, 1.0, 2.0, 3.0, 4.0]).collect::<Vec<_>>(), [rays, 5]),
            &dev(),
        );
        let weights = Tensor::<2>::from_data(
            TensorData::new((0..rays).flat_map(|_| masses).collect::<Vec<_>>(), [rays, 4]),
            &dev(),
        );
        let mut rng = Rng::new(11, 0);
        let x = vals(sample_pdf(bins.clone(), weights.clone(), samples, Some(&mut rng)));
        let mut hist = [0usize; 4];
        for v in &x {
            assert!((0.0..=4.0).contains(v));
            hist[(*v as usize).min(3)] += 1;
        }
        for (h, m) in hist.iter().zip(masses) {
            // the 1e-5 floor on weights gives the empty bin a mass of ~1e-5.
            let p = *h as f32 / x.len() as f32;
            assert!((p - m).abs() < 0.015, "histogram {hist:?}");
        }
        // Inside a bin the samples are uniform: mean of those in bin 1 is ~1.5.
        let in1: Vec<f32> = x.iter().copied().filter(|v| (1.0..2.0).contains(v)).collect();
        let mean = in1.iter().sum::<f32>() / in1.len() as f32;
        assert!((mean - 1.5).abs() < 0.02, "{mean}");
        // At evaluation the quantiles are u = i/7, and each sample is the inverse CDF of the
        // floored masses at u, in closed form (f64): x = j + (u − cdf_j) / pdf_j in bin j.
        let a = vals(sample_pdf(bins, weights, 8, None));
        let floored: Vec<f64> = masses.iter().map(|m| f64::from(*m) + 1e-5).collect();
        let total: f64 = floored.iter().sum();
        for (i, got) in a[..8].iter().enumerate() {
            let u = i as f64 / 7.0;
            let (mut lo, mut want) = (0.0, 4.0);
            for (j, w) in floored.iter().enumerate() {
                let p = w / total;
                if u < lo + p {
                    want = j as f64 + (u - lo) / p;
                    break;
                }
                lo += p;
            }
            assert!((f64::from(*got) - want).abs() < 1e-4, "sample {i}: {got} against {want} ({a:?})");
        }
    }
}
