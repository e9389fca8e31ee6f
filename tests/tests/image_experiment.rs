//! (a) The lecture's experiment as a test: on the fixed high-frequency procedural image, the
//! positional encoding ends far above the naive MLP after the same steps.
//!
//! Measured on flex with the presets and `train.steps = 300` (seed 0): PE 21.24 dB, naive
//! 10.61 dB, a 10.6 dB margin. The bar (8 dB, the issue's) sits below that margin.

use nerf_core::config::load_config;
use nerf_core::train::fit_image;
use nerf_data::procedural_image;
use nerf_tests::repo_root;

/// Measured (300 steps, flex, seed 0): held-out PSNR σ=3 16.83 dB vs σ=10 12.65 dB (4.2 dB);
/// σ=10 train 39.85 dB vs held-out 12.65 dB (27 dB). Bars set well below both.
const MARGIN_SCALE: f64 = 2.5;
const MARGIN_MEMORISE: f64 = 15.0;

fn final_psnr(preset: &str) -> f64 {
    let sets = vec!["train.steps=300".to_owned(), "backend=\"flex\"".to_owned()];
    let config = load_config(&repo_root().join("configs").join(preset), &sets).expect("preset").config;
    let image = procedural_image(config.data.image_size);
    let device = nerf_cli::backend::device(config.backend);
    let fit = fit_image(&config, &image, &device, &mut |_| std::ops::ControlFlow::Continue(())).expect("fit");
    assert_eq!(fit.steps, 300);
    fit.final_psnr
}

#[test]
fn positional_encoding_beats_the_naive_mlp_by_8_db() {
    let pe = final_psnr("image-pe.toml");
    let naive = final_psnr("image-naive.toml");
    eprintln!("PE {pe:.2} dB, naive {naive:.2} dB, margin {:.2} dB", pe - naive);
    assert!(pe - naive >= 8.0, "PE {pe:.2} dB vs naive {naive:.2} dB");
    // And the naive MLP really fails: it stays near a blur of the image.
    assert!(naive < 15.0, "naive MLP reached {naive:.2} dB: the image is not high-frequency enough");
}

fn holdout_fit(preset: &str, sets: &[&str]) -> nerf_core::train::ImageFit {
    let mut all = vec!["train.steps=300".to_owned(), "backend=\"flex\"".to_owned(), "data.holdout=\"grid\"".to_owned()];
    all.extend(sets.iter().map(|s| (*s).to_owned()));
    let config = load_config(&repo_root().join("configs").join(preset), &all).expect("preset").config;
    let image = procedural_image(config.data.image_size);
    let fit = fit_image(&config, &image, &nerf_cli::backend::device(config.backend), &mut |_| {
        std::ops::ControlFlow::Continue(())
    })
    .expect("fit");
    assert_eq!((fit.train_pixels, fit.val_pixels), (32 * 32, 64 * 64 - 32 * 32));
    fit
}

/// Tancik et al.'s other finding, on held-out pixels (`data.holdout = "grid"`): Fourier
/// features of a moderate scale generalise between the training pixels, while too large a
/// scale memorises them (high train PSNR, low held-out PSNR).
#[test]
fn too_large_a_fourier_scale_overfits_held_out_pixels() {
    let moderate = holdout_fit("image-gaussian.toml", &["model.encoding.scale=3.0"]);
    let large = holdout_fit("image-gaussian.toml", &["model.encoding.scale=10.0"]);
    eprintln!(
        "held-out PSNR: sigma 3 {:.2} dB (train {:.2}), sigma 10 {:.2} dB (train {:.2})",
        moderate.final_psnr, moderate.train_psnr, large.final_psnr, large.train_psnr
    );
    assert!(
        moderate.final_psnr - large.final_psnr >= MARGIN_SCALE,
        "σ=3 {:.2} vs σ=10 {:.2}",
        moderate.final_psnr,
        large.final_psnr
    );
    assert!(
        large.train_psnr - large.final_psnr >= MARGIN_MEMORISE,
        "σ=10 train {:.2} vs held-out {:.2}",
        large.train_psnr,
        large.final_psnr
    );
}
