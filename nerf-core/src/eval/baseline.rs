//! The constant-image baseline: the PSNR of the single colour that best fits (least squares)
//! the pixels a validation scores. A fit that ends within a dB of it has learned nothing but
//! the background: the collapse that a NeRF on lego (9.5 dB, its white background) and a
//! sweep's `collapsed` outcome are measured against. It is scored exactly as validation
//! scores a render (same frames, same columns, 8-bit round trip), so the two compare.

use nerf_data::{ImageData, SceneSplit};

use crate::config::EvalSection;
use crate::eval::frame_score::{rgb_quality_in, scored_columns, validation_frames};
use crate::eval::image_render::psnr_on;

/// The least-squares constant colour of `target`'s pixels `indices`: their mean.
fn mean_color(target: &ImageData, indices: impl Iterator<Item = usize>) -> [f32; 3] {
    let (mut sum, mut n) = ([0f64; 3], 0usize);
    for i in indices {
        for (c, s) in sum.iter_mut().enumerate() {
            *s += f64::from(target.pixels[i * 3 + c]);
        }
        n += 1;
    }
    sum.map(|s| (s / n.max(1) as f64) as f32)
}

fn constant(width: usize, height: usize, color: [f32; 3]) -> ImageData {
    ImageData::new(width, height, (0..width * height).flat_map(|_| color).collect())
}

/// Image fits: PSNR of the mean colour of `target`'s validation pixels `val_idx`, scored on
/// them as the fitter scores its render.
pub fn constant_image_psnr(target: &ImageData, val_idx: &[usize]) -> f64 {
    let color = mean_color(target, val_idx.iter().copied());
    psnr_on(&constant(target.width, target.height, color), target, val_idx)
}

/// Scenes: the mean PSNR, over the frames and columns validation scores (`eval.val_images`,
/// `eval.appearance`), of the one colour that best fits all their pixels composited on the
/// split's background.
pub fn constant_scene_psnr(split: &SceneSplit, eval: &EvalSection) -> f64 {
    let frames = validation_frames(split, eval.val_images);
    let targets: Vec<ImageData> =
        frames.iter().map(|&f| split.frames[f].image.composite(split.background).round_trip_8bit()).collect();
    let (mut sum, mut n) = ([0f64; 3], 0f64);
    for t in &targets {
        let columns = scored_columns(eval, t.width);
        let c = mean_color(t, (0..t.height).flat_map(|r| columns.clone().map(move |x| r * t.width + x)));
        let count = (t.height * columns.len()) as f64;
        for k in 0..3 {
            sum[k] += f64::from(c[k]) * count;
        }
        n += count;
    }
    let color = sum.map(|s| (s / n.max(1.0)) as f32);
    let total: f64 = frames
        .iter()
        .zip(&targets)
        .map(|(&f, t)| rgb_quality_in(&constant(t.width, t.height, color), split, f, scored_columns(eval, t.width)).0)
        .sum();
    total / frames.len().max(1) as f64
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Oracle: half the validation pixels black and half white, so the best constant is grey 0.5
    /// (8-bit: 128/255) and the MSE is (128/255)² on one half and (127/255)² on the other.
    #[test]
    fn constant_image_psnr_is_the_mean_colours_score() {
        let pixels = (0..8).flat_map(|i| if i % 2 == 0 { [0.0; 3] } else { [1.0; 3] }).collect();
        let target = ImageData::new(4, 2, pixels);
        let val: Vec<usize> = (0..8).collect();
        let (a, b) = (128.0f64 / 255.0, 127.0f64 / 255.0);
        let expected = -10.0 * ((a * a + b * b) / 2.0).log10();
        assert!((constant_image_psnr(&target, &val) - expected).abs() < 1e-4, "{}", constant_image_psnr(&target, &val));
        // On the white pixels alone the best constant is white: a perfect (infinite) score.
        let white: Vec<usize> = (1..8).step_by(2).collect();
        assert!(constant_image_psnr(&target, &white) > 90.0);
    }
}
