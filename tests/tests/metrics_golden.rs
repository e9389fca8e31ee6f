//! (d) PSNR and SSIM against scikit-image golden values (`tests/golden/metrics_golden.py`).

use nerf_core::eval::metrics::{psnr, ssim};
use nerf_tests::repo_root;

fn pattern(case: &str, h: usize, w: usize, ch: usize) -> (Vec<f32>, Vec<f32>) {
    let mut a = Vec::new();
    let mut b = Vec::new();
    for r in 0..h {
        for c in 0..w {
            for k in 0..ch {
                let (r, c, k) = (r as f64, c as f64, k as f64);
                let (va, vb) = match case {
                    "smooth_vs_shifted" => (
                        0.5 + 0.4 * (0.31 * c + 0.17 * r + 1.3 * k).sin(),
                        0.5 + 0.35 * (0.31 * c + 0.17 * r + 1.3 * k + 0.4).sin() + 0.05 * (2.1 * c - 1.3 * r + k).cos(),
                    ),
                    "quantised" => {
                        let a = 0.5 + 0.4 * (0.31 * c + 0.17 * r + 1.3 * k).sin();
                        (a, ((a * 0.9 + 0.05) * 255.0).round_ties_even() / 255.0)
                    }
                    "anticorrelated_grey" => {
                        let a = (r * 7.0 + c * 3.0).rem_euclid(16.0) / 15.0;
                        (a, 1.0 - a)
                    }
                    other => panic!("unknown golden case {other}"),
                };
                a.push(va as f32);
                b.push(vb as f32);
            }
        }
    }
    (a, b)
}

#[test]
fn psnr_and_ssim_match_scikit_image() {
    let text = std::fs::read_to_string(repo_root().join("tests/golden/metrics_golden.json")).expect("golden file");
    let golden: serde_json::Value = serde_json::from_str(&text).expect("json");
    let cases = golden["cases"].as_array().expect("cases");
    assert_eq!(cases.len(), 3);
    for case in cases {
        let name = case["name"].as_str().expect("name");
        let dim = |k: &str| case[k].as_u64().expect("dim") as usize;
        let (h, w, ch) = (dim("height"), dim("width"), dim("channels"));
        let (a, b) = pattern(name, h, w, ch);
        let want_psnr = case["psnr"].as_f64().expect("psnr");
        let want_ssim = case["ssim"].as_f64().expect("ssim");
        let got_psnr = psnr(&a, &b);
        let got_ssim = ssim(&a, &b, w, h, ch).expect("image larger than the window");
        assert!((got_psnr - want_psnr).abs() < 1e-6, "{name}: psnr {got_psnr} vs {want_psnr}");
        assert!((got_ssim - want_ssim).abs() < 1e-6, "{name}: ssim {got_ssim} vs {want_ssim}");
    }
}
