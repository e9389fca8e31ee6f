//! (a) The lecture's experiment as a test: on the fixed high-frequency procedural image, the
//! positional encoding ends far above the naive MLP after the same steps.
//!
//! Measured on flex with the presets and `train.steps = 300` (see the README): PE ≈ XX dB,
//! naive ≈ YY dB. The bar (8 dB, the issue's) sits below that margin.

use nerf_core::config::load_config;
use nerf_core::fit_image;
use nerf_data::procedural_image;
use nerf_tests::repo_root;

fn final_psnr(preset: &str) -> f64 {
    let sets = vec!["train.steps=300".to_owned(), "backend=\"flex\"".to_owned()];
    let config = load_config(&repo_root().join("configs").join(preset), &sets).expect("preset").config;
    let image = procedural_image(config.data.image_size);
    let device = nerf_cli::backend::device(config.backend);
    let fit = fit_image(&config, &image, &device, &mut |_| {}).expect("fit");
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
