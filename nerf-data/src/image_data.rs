//! An RGB image in linear `[0, 1]` floats, row-major, as the fitters consume it.
//!
//! Convention: pixel `(row, col)` has its centre at the normalised coordinate
//! `((col + 0.5) / width, (row + 0.5) / height)`, so coordinates lie strictly inside `(0, 1)`
//! and row 0 is the top of the image. Values are the 8-bit code values divided by 255 (no
//! gamma decoding: the fit reproduces the file's values). Alpha, if present, is composited
//! on white.

use std::path::Path;

use crate::error::DataError;

/// An RGB image with `f32` channels in `[0, 1]`, stored row-major as `[height, width, 3]`.
#[derive(Debug, Clone, PartialEq)]
pub struct ImageData {
    pub width: usize,
    pub height: usize,
    /// `height * width * 3` values, row-major, RGB interleaved.
    pub pixels: Vec<f32>,
}

impl ImageData {
    /// Builds an image from `[height, width, 3]` row-major values.
    ///
    /// # Panics
    /// If `pixels.len() != width * height * 3` (a programming error, not user input).
    pub fn new(width: usize, height: usize, pixels: Vec<f32>) -> Self {
        assert_eq!(pixels.len(), width * height * 3, "ImageData::new: wrong pixel count");
        Self { width, height, pixels }
    }

    /// Number of pixels.
    pub fn len(&self) -> usize {
        self.width * self.height
    }

    /// True when the image has no pixels.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Loads a PNG or JPEG. Alpha is composited on white. Errors name the file.
    pub fn load(path: &Path) -> Result<Self, DataError> {
        let bytes = read_image_bytes(path)?;
        let decoded = image::load_from_memory(&bytes)
            .map_err(|e| DataError::Decode { path: path.to_path_buf(), message: e.to_string() })?;
        let rgba = decoded.to_rgba8();
        let (w, h) = rgba.dimensions();
        if w == 0 || h == 0 {
            return Err(DataError::NoPixels { path: path.to_path_buf(), width: w, height: h });
        }
        let mut pixels = Vec::with_capacity((w * h * 3) as usize);
        for p in rgba.pixels() {
            let a = f32::from(p[3]) / 255.0;
            for c in 0..3 {
                let v = f32::from(p[c]) / 255.0;
                pixels.push(v * a + (1.0 - a));
            }
        }
        Ok(Self::new(w as usize, h as usize, pixels))
    }

    /// Normalised pixel-centre coordinates `[x, y]` of every pixel, row-major
    /// (`x = (col + 0.5) / width`, `y = (row + 0.5) / height`).
    pub fn coordinates(&self) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.len() * 2);
        for row in 0..self.height {
            for col in 0..self.width {
                out.push((col as f32 + 0.5) / self.width as f32);
                out.push((row as f32 + 0.5) / self.height as f32);
            }
        }
        out
    }

    /// The image quantised to 8 bits (round to nearest, clamped), as saved in a PNG.
    pub fn to_rgb8(&self) -> Vec<u8> {
        self.pixels.iter().map(|&v| quantize(v)).collect()
    }

    /// The 8-bit round trip: what a reader of the saved PNG sees, back in `[0, 1]`.
    pub fn round_trip_8bit(&self) -> Self {
        let pixels = self.pixels.iter().map(|&v| f32::from(quantize(v)) / 255.0).collect();
        Self::new(self.width, self.height, pixels)
    }

    /// Saves as an 8-bit PNG, atomically.
    pub fn save_png(&self, path: &Path) -> Result<(), DataError> {
        let buf =
            image::RgbImage::from_raw(self.width as u32, self.height as u32, self.to_rgb8()).ok_or_else(|| {
                DataError::Encode {
                    path: path.to_path_buf(),
                    message: "pixel buffer does not match the image size".into(),
                }
            })?;
        let mut bytes = Vec::new();
        buf.write_to(&mut std::io::Cursor::new(&mut bytes), image::ImageFormat::Png)
            .map_err(|e| DataError::Encode { path: path.to_path_buf(), message: e.to_string() })?;
        crate::atomic_file::atomic_write(path, &bytes)
    }
}

/// Reads an image file's bytes: typed errors for a missing, unreadable or empty file.
pub(crate) fn read_image_bytes(path: &Path) -> Result<Vec<u8>, DataError> {
    let bytes = match std::fs::read(path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
            return Err(DataError::NotFound { path: path.to_path_buf() });
        }
        Err(source) => return Err(DataError::Io { path: path.to_path_buf(), source }),
    };
    if bytes.is_empty() {
        return Err(DataError::Empty { path: path.to_path_buf() });
    }
    Ok(bytes)
}

fn quantize(v: f32) -> u8 {
    let v = if v.is_nan() { 0.0 } else { v };
    (v.clamp(0.0, 1.0) * 255.0).round() as u8
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coordinates_are_pixel_centres() {
        let img = ImageData::new(4, 2, vec![0.0; 24]);
        let c = img.coordinates();
        assert_eq!(&c[0..2], &[0.125, 0.25]);
        // last pixel: col 3, row 1
        assert_eq!(&c[14..16], &[0.875, 0.75]);
    }

    #[test]
    fn png_round_trip_is_the_8bit_quantisation() {
        let dir = std::env::temp_dir().join(format!("nerf-img-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let path = dir.join("x.png");
        let img = ImageData::new(2, 1, vec![0.0, 0.5, 1.0, 0.2, 0.7, 0.999]);
        img.save_png(&path).expect("save");
        let back = ImageData::load(&path).expect("load");
        assert_eq!(back, img.round_trip_8bit());
        assert_eq!(back.to_rgb8(), vec![0, 128, 255, 51, 179, 255]);
        std::fs::remove_dir_all(&dir).ok();
    }

    #[test]
    fn bad_files_give_typed_errors_naming_the_file() {
        let dir = std::env::temp_dir().join(format!("nerf-img-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).expect("dir");
        let missing = dir.join("missing.png");
        let e = ImageData::load(&missing).expect_err("missing");
        assert!(matches!(e, DataError::NotFound { .. }));
        assert!(e.to_string().contains("missing.png"));

        let empty = dir.join("empty.png");
        std::fs::write(&empty, b"").expect("write");
        assert!(matches!(ImageData::load(&empty), Err(DataError::Empty { .. })));

        let junk = dir.join("junk.png");
        std::fs::write(&junk, b"\x89PNG\r\n\x1a\n\0\0\0\rIHDR\0\0").expect("write");
        let e = ImageData::load(&junk).expect_err("truncated");
        assert!(matches!(e, DataError::Decode { .. }), "{e}");
        assert!(e.to_string().contains("junk.png"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
