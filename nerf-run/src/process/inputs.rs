//! The photos `process` gives COLMAP: a folder's PNG and JPEG files (what the loader reads),
//! sorted by name, each name checked by the one file-name rule, each file's size read from its
//! header. Refused, naming the file: an empty folder, a folder with no image, a single image,
//! a file with an image's extension that does not decode, and, with a shared camera, an image
//! whose size differs from the first. Other files are skipped and named.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use nerf_data::ByteImage;

use crate::run::slug::checked_name;

/// Most images one capture may hold (bounded before anything is read).
pub const MAX_IMAGES: usize = 20_000;
/// Fewest images COLMAP can pose.
pub const MIN_IMAGES: usize = 2;

/// One input photo.
#[derive(Debug, Clone, PartialEq)]
pub struct InputImage {
    pub name: String,
    pub path: PathBuf,
    pub width: u32,
    pub height: u32,
}

/// The images of a folder and the files skipped.
#[derive(Debug, Clone, PartialEq)]
pub struct FoundImages {
    pub images: Vec<InputImage>,
    pub skipped: Vec<String>,
}

/// Whether `name`'s extension is one the loader reads (PNG, JPEG).
pub fn is_image_name(name: &str) -> bool {
    let lower = name.to_ascii_lowercase();
    [".png", ".jpg", ".jpeg"].iter().any(|e| lower.ends_with(e))
}

/// The images in `dir` (see the module doc); `shared`: one camera, so one size.
pub fn collect_images(dir: &Path, shared: bool) -> Result<FoundImages> {
    if !dir.is_dir() {
        bail!("--images {}: not a folder", dir.display());
    }
    let mut names = Vec::new();
    let mut skipped = Vec::new();
    for entry in std::fs::read_dir(dir).with_context(|| format!("reading {}", dir.display()))? {
        let entry = entry.with_context(|| format!("reading {}", dir.display()))?;
        let name = entry.file_name().to_string_lossy().into_owned();
        if name.starts_with('.') {
            continue;
        }
        if entry.path().is_file() && is_image_name(&name) {
            names.push(name);
            if names.len() > MAX_IMAGES {
                bail!("{} holds more than {MAX_IMAGES} images: process a subset", dir.display());
            }
        } else {
            skipped.push(name);
        }
    }
    names.sort();
    skipped.sort();
    if names.is_empty() {
        if skipped.is_empty() {
            bail!("{} is empty: put the photos (PNG or JPEG) there", dir.display());
        }
        bail!(
            "{} holds no PNG or JPEG image (found {}): COLMAP and the loader read PNG and JPEG",
            dir.display(),
            crate::process::preview(&skipped)
        );
    }
    if names.len() < MIN_IMAGES {
        bail!(
            "{} holds one image ({}): COLMAP poses a camera from at least {MIN_IMAGES} overlapping photos",
            dir.display(),
            names[0]
        );
    }
    let mut images: Vec<InputImage> = Vec::with_capacity(names.len());
    for name in names {
        checked_name("image", &name).with_context(|| format!("in {}: rename the file", dir.display()))?;
        let path = dir.join(&name);
        let (width, height) = image::image_dimensions(&path)
            .with_context(|| format!("{} is not an image that can be read", path.display()))?;
        if let Some(first) = images.first().filter(|f| shared && (f.width, f.height) != (width, height)) {
            bail!(
                "{name} is {width}×{height} but {} is {}×{}: a shared camera (--camera single) needs one image size; \
                 use --camera per-image, or resize the photos",
                first.name,
                first.width,
                first.height
            );
        }
        images.push(InputImage { name, path, width, height });
    }
    // A size the header claims but the data does not hold is found when decoding: decode all.
    for im in &images {
        ByteImage::load(&im.path).with_context(|| format!("{} does not decode", im.path.display()))?;
    }
    Ok(FoundImages { images, skipped })
}

/// Copies `images` into `dir` (created), under their names.
pub fn copy_images(images: &[InputImage], dir: &Path) -> Result<()> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    for im in images {
        std::fs::copy(&im.path, dir.join(&im.name))
            .with_context(|| format!("copying {} to {}", im.path.display(), dir.display()))?;
    }
    Ok(())
}

/// Writes each of `names` from `from` to `to` downscaled by `factor` (area filter), in the
/// format its extension names.
pub fn write_downscaled(from: &Path, to: &Path, names: &[String], factor: usize) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("creating {}", to.display()))?;
    for name in names {
        let src = from.join(name);
        let small = ByteImage::load(&src)?.downscale(factor);
        if small.width == 0 || small.height == 0 {
            bail!("{} is smaller than {factor} pixels: --downscale {factor} leaves nothing", src.display());
        }
        let color = if small.channels == 4 { image::ColorType::Rgba8 } else { image::ColorType::Rgb8 };
        let dst = to.join(name);
        image::save_buffer(&dst, &small.data, small.width as u32, small.height as u32, color)
            .with_context(|| format!("writing {}", dst.display()))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn png(path: &Path, w: u32, h: u32) {
        image::save_buffer(path, &vec![128u8; (w * h * 3) as usize], w, h, image::ColorType::Rgb8).unwrap();
    }

    #[test]
    fn bad_photo_folders_are_refused_naming_the_file() {
        let root = std::env::temp_dir().join(format!("nerf-inputs-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let err = |shared| collect_images(&root, shared).map(|_| ()).unwrap_err().to_string();
        assert!(err(true).contains("is empty"), "{}", err(true));
        std::fs::write(root.join("notes.txt"), b"hi").unwrap();
        assert!(err(true).contains("no PNG or JPEG image (found notes.txt)"), "{}", err(true));
        png(&root.join("a.png"), 8, 6);
        assert!(err(true).contains("one image (a.png)"), "{}", err(true));
        png(&root.join("b.png"), 6, 8);
        assert!(err(true).contains("b.png is 6×8 but a.png is 8×6"), "{}", err(true));
        let found = collect_images(&root, false).unwrap();
        assert_eq!(found.images.iter().map(|i| i.name.as_str()).collect::<Vec<_>>(), ["a.png", "b.png"]);
        assert_eq!(found.skipped, ["notes.txt"]);
        std::fs::write(root.join("c.jpg"), b"not a jpeg").unwrap();
        assert!(format!("{:#}", collect_images(&root, false).unwrap_err()).contains("c.jpg"));
        std::fs::remove_file(root.join("c.jpg")).unwrap();
        png(&root.join("d e.png"), 8, 6);
        assert!(format!("{:#}", collect_images(&root, false).unwrap_err()).contains("\"d e.png\" cannot name a file"));
        let _ = std::fs::remove_dir_all(&root);
    }
}
