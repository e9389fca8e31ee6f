//! The embedded default image: a procedural `size × size` RGB picture with high-frequency
//! content, so the quickstart and the tests need no file.
//!
//! With `u = (col + 0.5) / size`, `v = (row + 0.5) / size`, `r = |(u, v) − (½, ½)|`:
//! - R: an 8-pixel checkerboard (period 16 px), values 0.1 / 0.9;
//! - G: concentric rings `½ + 0.4·cos(2π·12·r)`;
//! - B: `½ + 0.2·sin(2π·10·(u + v)) + 0.2·(checker − ½)` diagonal stripes.
//!
//! The values are then quantised to 8 bits (`round(255·v)/255`), exactly as if the image had
//! been loaded from a PNG, so the embedded target and a saved `target.png` are identical.
//!
//! A naive coordinate MLP reproduces only a blur of it; Fourier features recover the detail.

use crate::image_data::ImageData;

/// The procedural test image at `size × size` pixels.
pub fn procedural_image(size: usize) -> ImageData {
    let mut pixels = Vec::with_capacity(size * size * 3);
    for row in 0..size {
        for col in 0..size {
            let u = (col as f32 + 0.5) / size as f32;
            let v = (row as f32 + 0.5) / size as f32;
            let checker = if ((row / 8) + (col / 8)) % 2 == 0 { 1.0 } else { 0.0 };
            let r = ((u - 0.5).powi(2) + (v - 0.5).powi(2)).sqrt();
            let tau = std::f32::consts::TAU;
            pixels.push(0.1 + 0.8 * checker);
            pixels.push(0.5 + 0.4 * (tau * 12.0 * r).cos());
            pixels.push(0.5 + 0.2 * (tau * 10.0 * (u + v)).sin() + 0.2 * (checker - 0.5));
        }
    }
    ImageData::new(size, size, pixels).round_trip_8bit()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_in_range_and_checker_period() {
        let img = procedural_image(32);
        assert!(img.pixels.iter().all(|v| (0.0..=1.0).contains(v)));
        // R channel of (0,0) is 0.9, of (0,8) is 0.1, of (0,16) is 0.9 again.
        let red = |row: usize, col: usize| img.pixels[(row * 32 + col) * 3];
        // 0.9 and 0.1 quantise to 230/255 and 26/255.
        assert_eq!(red(0, 0), 230.0 / 255.0);
        assert_eq!(red(0, 8), 26.0 / 255.0);
        assert_eq!(red(0, 16), 230.0 / 255.0);
        assert_eq!(red(8, 8), 230.0 / 255.0);
        assert_eq!(img, img.round_trip_8bit(), "already 8-bit");
    }
}
