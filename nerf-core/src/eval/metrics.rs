//! Image metrics: MSE, PSNR and SSIM on `[0, 1]` images (data range 1).
//!
//! SSIM follows Wang et al. 2004 as the NeRF benchmarks compute it: an 11×11 Gaussian window
//! with σ = 1.5 (separable, normalised to sum 1), K₁ = 0.01, K₂ = 0.03, statistics over the
//! *valid* region only (no padding), population (not sample) covariances, averaged over the
//! valid positions and the channels. Golden values: `tests/golden/metrics_golden.py`
//! (scikit-image `structural_similarity(..., gaussian_weights=True, sigma=1.5,
//! use_sample_covariance=False, data_range=1)`, which crops the same border).

/// Mean squared error over all values. Panics if the lengths differ (a programming error).
pub fn mse(a: &[f32], b: &[f32]) -> f64 {
    assert_eq!(a.len(), b.len(), "mse: length mismatch");
    if a.is_empty() {
        return 0.0;
    }
    a.iter().zip(b).map(|(&x, &y)| (f64::from(x) - f64::from(y)).powi(2)).sum::<f64>() / a.len() as f64
}

/// PSNR in dB for data range 1: `−10·log₁₀(mse)`; `+∞` for identical images.
pub fn psnr_from_mse(mse: f64) -> f64 {
    -10.0 * mse.log10()
}

/// PSNR in dB between two `[0, 1]` images.
pub fn psnr(a: &[f32], b: &[f32]) -> f64 {
    psnr_from_mse(mse(a, b))
}

const WINDOW: usize = 11;
const SIGMA: f64 = 1.5;

fn gaussian_window() -> [f64; WINDOW] {
    let mut w = [0.0; WINDOW];
    let r = (WINDOW / 2) as f64;
    for (i, v) in w.iter_mut().enumerate() {
        let x = i as f64 - r;
        *v = (-x * x / (2.0 * SIGMA * SIGMA)).exp();
    }
    let s: f64 = w.iter().sum();
    w.iter_mut().for_each(|v| *v /= s);
    w
}

/// Valid-region separable filtering of one channel.
fn filter_valid(x: &[f64], width: usize, height: usize, w: &[f64; WINDOW]) -> Vec<f64> {
    let ow = width + 1 - WINDOW;
    let oh = height + 1 - WINDOW;
    let mut rows = vec![0.0; height * ow];
    for y in 0..height {
        for ox in 0..ow {
            rows[y * ow + ox] = (0..WINDOW).map(|k| w[k] * x[y * width + ox + k]).sum();
        }
    }
    let mut out = vec![0.0; oh * ow];
    for oy in 0..oh {
        for ox in 0..ow {
            out[oy * ow + ox] = (0..WINDOW).map(|k| w[k] * rows[(oy + k) * ow + ox]).sum();
        }
    }
    out
}

/// SSIM between two `[height, width, channels]` row-major images with values in `[0, 1]`.
/// Returns `None` when the image is smaller than the 11×11 window.
pub fn ssim(a: &[f32], b: &[f32], width: usize, height: usize, channels: usize) -> Option<f64> {
    assert_eq!(a.len(), width * height * channels, "ssim: size mismatch (a)");
    assert_eq!(b.len(), a.len(), "ssim: size mismatch (b)");
    if width < WINDOW || height < WINDOW {
        return None;
    }
    let (c1, c2) = (0.01f64.powi(2), 0.03f64.powi(2));
    let w = gaussian_window();
    let mut total = 0.0;
    let mut count = 0usize;
    for c in 0..channels {
        let chan = |img: &[f32]| -> Vec<f64> { img.iter().skip(c).step_by(channels).map(|&v| f64::from(v)).collect() };
        let (x, y) = (chan(a), chan(b));
        let prod = |p: &[f64], q: &[f64]| -> Vec<f64> { p.iter().zip(q).map(|(u, v)| u * v).collect() };
        let mx = filter_valid(&x, width, height, &w);
        let my = filter_valid(&y, width, height, &w);
        let mxx = filter_valid(&prod(&x, &x), width, height, &w);
        let myy = filter_valid(&prod(&y, &y), width, height, &w);
        let mxy = filter_valid(&prod(&x, &y), width, height, &w);
        for i in 0..mx.len() {
            let (ux, uy) = (mx[i], my[i]);
            let vx = mxx[i] - ux * ux;
            let vy = myy[i] - uy * uy;
            let cov = mxy[i] - ux * uy;
            total += ((2.0 * ux * uy + c1) * (2.0 * cov + c2)) / ((ux * ux + uy * uy + c1) * (vx + vy + c2));
            count += 1;
        }
    }
    Some(total / count as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn closed_forms() {
        let a = vec![0.5f32; 12 * 12 * 3];
        let b: Vec<f32> = a.iter().map(|v| v + 0.25).collect(); // exact in f32
        assert_eq!(mse(&a, &b), 0.0625);
        assert!((psnr(&a, &b) - 10.0 * 16f64.log10()).abs() < 1e-12);
        assert!(psnr(&a, &a).is_infinite());
        // Identical images: SSIM exactly 1.
        assert!((ssim(&a, &a, 12, 12, 3).expect("big enough") - 1.0).abs() < 1e-12);
        // Constant images: SSIM = (2·μx·μy + C1) / (μx² + μy² + C1).
        let want = (2.0 * 0.5 * 0.75 + 1e-4) / (0.25 + 0.5625 + 1e-4);
        let got = ssim(&a, &b, 12, 12, 3).expect("big enough");
        assert!((got - want).abs() < 1e-6, "{got} vs {want}");
        assert!(ssim(&a[..300], &b[..300], 10, 10, 3).is_none());
    }
}
