//! Rendering and scoring a coordinate field as a whole image.

use burn::prelude::*;
use nerf_data::ImageData;

use crate::eval::metrics::{psnr, ssim};
use crate::field::coordinate_field::CoordinateField;

/// Pixels per forward pass when rendering the whole image (bounds memory).
const RENDER_CHUNK: usize = 1 << 16;

/// Renders every pixel of a `width × height` image with `model` (no gradients).
pub fn render_image(model: &CoordinateField, width: usize, height: usize, device: &Device) -> ImageData {
    let coords = ImageData::new(width, height, vec![0.0; width * height * 3]).coordinates();
    let n = width * height;
    let mut pixels = Vec::with_capacity(n * 3);
    let mut start = 0;
    while start < n {
        let len = RENDER_CHUNK.min(n - start);
        let x =
            Tensor::<2>::from_data(TensorData::new(coords[start * 2..(start + len) * 2].to_vec(), [len, 2]), device);
        let out = model.forward(x).into_data().convert::<f32>();
        pixels.extend(out.iter::<f32>());
        start += len;
    }
    ImageData::new(width, height, pixels)
}

/// PSNR and SSIM of `render` (8-bit round-tripped) against `target`, over all pixels.
pub fn image_quality(render: &ImageData, target: &ImageData) -> (f64, Option<f64>) {
    let r8 = render.round_trip_8bit();
    let p = psnr(&r8.pixels, &target.pixels);
    let s = ssim(&r8.pixels, &target.pixels, target.width, target.height, 3);
    (p, s)
}

/// PSNR of the 8-bit round-tripped `render` on the pixels `indices` only.
pub fn psnr_on(render: &ImageData, target: &ImageData, indices: &[usize]) -> f64 {
    let r8 = render.round_trip_8bit();
    let pick = |img: &ImageData| -> Vec<f32> {
        indices.iter().flat_map(|&i| img.pixels[i * 3..i * 3 + 3].iter().copied()).collect()
    };
    psnr(&pick(&r8), &pick(target))
}
