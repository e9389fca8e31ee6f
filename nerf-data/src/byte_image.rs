//! Compact 8-bit images for scenes: RGB or straight-alpha RGBA, composited on a background
//! when pixels are read (so a training run can choose white, black or random backgrounds).

use std::path::Path;

use crate::error::DataError;
use crate::image_data::ImageData;

/// An 8-bit image, row-major, 3 (RGB) or 4 (RGBA, straight alpha) channels.
#[derive(Debug, Clone, PartialEq)]
pub struct ByteImage {
    pub width: usize,
    pub height: usize,
    pub channels: usize,
    pub data: Vec<u8>,
}

impl ByteImage {
    /// Reads a PNG or JPEG, keeping alpha when the file has it. Errors name the file.
    pub fn load(path: &Path) -> Result<Self, DataError> {
        let bytes = crate::image_data::read_image_bytes(path)?;
        let decoded = image::load_from_memory(&bytes)
            .map_err(|e| DataError::Decode { path: path.to_path_buf(), message: e.to_string() })?;
        let (w, h) = (decoded.width() as usize, decoded.height() as usize);
        if w == 0 || h == 0 {
            return Err(DataError::NoPixels { path: path.to_path_buf(), width: w as u32, height: h as u32 });
        }
        Ok(if decoded.color().has_alpha() {
            Self { width: w, height: h, channels: 4, data: decoded.to_rgba8().into_raw() }
        } else {
            Self { width: w, height: h, channels: 3, data: decoded.to_rgb8().into_raw() }
        })
    }

    /// Saves as an 8-bit PNG (RGB or RGBA as it is), atomically.
    pub fn save_png(&self, path: &Path) -> Result<(), DataError> {
        let encode = |message: String| DataError::Encode { path: path.to_path_buf(), message };
        let (w, h) = (self.width as u32, self.height as u32);
        let mut bytes = Vec::new();
        let cursor = &mut std::io::Cursor::new(&mut bytes);
        let written =
            match self.channels {
                4 => image::RgbaImage::from_raw(w, h, self.data.clone())
                    .map(|b| b.write_to(cursor, image::ImageFormat::Png)),
                3 => image::RgbImage::from_raw(w, h, self.data.clone())
                    .map(|b| b.write_to(cursor, image::ImageFormat::Png)),
                _ => None,
            };
        written
            .ok_or_else(|| encode("pixel buffer does not match the image size".into()))?
            .map_err(|e| encode(e.to_string()))?;
        crate::atomic_file::atomic_write(path, &bytes)
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// True when there are no pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Pixel `i` (row-major) in `[0, 1]`, alpha-composited on `background`:
    /// `c·a + background·(1 − a)` with straight alpha.
    pub fn rgb(&self, i: usize, background: [f32; 3]) -> [f32; 3] {
        let p = &self.data[i * self.channels..(i + 1) * self.channels];
        let c = |k: usize| f32::from(p[k]) / 255.0;
        if self.channels == 4 {
            let a = c(3);
            [0, 1, 2].map(|k| c(k) * a + background[k] * (1.0 - a))
        } else {
            [c(0), c(1), c(2)]
        }
    }

    /// Alpha of pixel `i` (1 for RGB images).
    pub fn alpha(&self, i: usize) -> f32 {
        if self.channels == 4 { f32::from(self.data[i * 4 + 3]) / 255.0 } else { 1.0 }
    }

    /// The whole image composited on `background`.
    pub fn composite(&self, background: [f32; 3]) -> ImageData {
        let pixels = (0..self.len()).flat_map(|i| self.rgb(i, background)).collect();
        ImageData::new(self.width, self.height, pixels)
    }

    /// Downscales by an integer `factor` with an area (box) filter; colours are averaged
    /// weighted by alpha (premultiplied), so transparent pixels do not bleed. Trailing rows and
    /// columns that do not fill a block are dropped.
    pub fn downscale(&self, factor: usize) -> Self {
        if factor <= 1 {
            return self.clone();
        }
        let (w, h) = (self.width / factor, self.height / factor);
        let ch = self.channels;
        let mut data = Vec::with_capacity(w * h * ch);
        for row in 0..h {
            for col in 0..w {
                let mut acc = [0f64; 4];
                for dy in 0..factor {
                    for dx in 0..factor {
                        let i = (row * factor + dy) * self.width + col * factor + dx;
                        let p = &self.data[i * ch..(i + 1) * ch];
                        let a = if ch == 4 { f64::from(p[3]) } else { 255.0 };
                        for k in 0..3 {
                            acc[k] += f64::from(p[k]) * a;
                        }
                        acc[3] += a;
                    }
                }
                let n = (factor * factor) as f64;
                for k in 0..3 {
                    let v = if acc[3] > 0.0 { acc[k] / acc[3] } else { 0.0 };
                    data.push(v.round().clamp(0.0, 255.0) as u8);
                }
                if ch == 4 {
                    data.push((acc[3] / n).round().clamp(0.0, 255.0) as u8);
                }
            }
        }
        Self { width: w, height: h, channels: ch, data }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn straight_alpha_composites_and_area_downscale() {
        // 2×2 RGBA: opaque red, transparent (colour ignored), half-transparent blue, opaque white.
        let img = ByteImage {
            width: 2,
            height: 2,
            channels: 4,
            data: vec![255, 0, 0, 255, 0, 255, 0, 0, 0, 0, 255, 128, 255, 255, 255, 255],
        };
        assert_eq!(img.rgb(0, [1.0; 3]), [1.0, 0.0, 0.0]);
        assert_eq!(img.rgb(1, [0.2, 0.3, 0.4]), [0.2, 0.3, 0.4]);
        let b = img.rgb(2, [0.0; 3]);
        assert!((b[2] - 128.0 / 255.0).abs() < 1e-6 && b[0] == 0.0);
        let small = img.downscale(2);
        assert_eq!((small.width, small.height), (1, 1));
        // Alpha: mean of 255, 0, 128, 255 = 159.5 → 160. Colour: alpha-weighted mean; the
        // transparent green pixel contributes nothing.
        assert_eq!(small.data[3], 160);
        assert_eq!(small.data[1], ((255.0 * 255.0) / (255.0 + 128.0 + 255.0f64)).round() as u8);
    }
}
