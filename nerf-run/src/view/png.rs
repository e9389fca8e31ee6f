//! PNG bytes of the viewer's images (in memory: nothing is written to disk).

use image::{ImageFormat, RgbImage};
use nerf_data::ImageData;

/// The 8-bit PNG encoding of `image`.
pub fn png_bytes(image: &ImageData) -> Result<Vec<u8>, String> {
    let rgb = RgbImage::from_raw(image.width as u32, image.height as u32, image.to_rgb8())
        .ok_or_else(|| format!("a {}x{} image has the wrong number of values", image.width, image.height))?;
    let mut out = std::io::Cursor::new(Vec::new());
    rgb.write_to(&mut out, ImageFormat::Png).map_err(|e| format!("cannot encode a PNG: {e}"))?;
    Ok(out.into_inner())
}

/// A map of values as a grey image: `lo` … `hi` to black … white (white … black if `invert`),
/// clamped.
pub fn grey_map(values: &[f32], lo: f32, hi: f32, width: usize, height: usize, invert: bool) -> ImageData {
    let span = (hi - lo).max(1e-6);
    let pixels = values
        .iter()
        .flat_map(|&v| {
            let x = ((v - lo) / span).clamp(0.0, 1.0);
            let x = if invert { 1.0 - x } else { x };
            [x, x, x]
        })
        .collect();
    ImageData::new(width, height, pixels)
}
