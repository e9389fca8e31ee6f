//! The scene formats, each in its own file, and the one place that picks between them:
//! [`load_split`] reads the split a `[data]` table names, [`load_scene`] one format from a
//! path, [`detect_kind`] tells a folder's format from its layout.

pub mod blender;
pub mod colmap;
pub mod instant_ngp;
pub mod llff;
pub mod npy;

use std::path::Path;

use crate::byte_image::ByteImage;
use crate::data_kind::DataKind;
use crate::data_section::DataSection;
use crate::error::DataError;
use crate::procedural::scene::ProceduralScene;
use crate::procedural::sky::Sky;
use crate::scene::{SceneSplit, Split};
use crate::wild::make_wild;

/// Reads a frame's image and downscales it by `factor` (area filter), refusing a factor that
/// leaves no pixels.
pub(crate) fn read_frame_image(path: &Path, factor: usize) -> Result<ByteImage, DataError> {
    let image = ByteImage::load(path)?;
    let factor = factor.max(1);
    if image.width / factor == 0 || image.height / factor == 0 {
        return Err(DataError::DownscaleTooLarge {
            path: path.to_path_buf(),
            factor,
            width: image.width,
            height: image.height,
        });
    }
    Ok(image.downscale(factor))
}

/// Detects the layout of `path`: `transforms_train.json` (Blender), `transforms.json` or a
/// `.json` file (instant-ngp), `poses_bounds.npy` (LLFF), a COLMAP model in `sparse/0`, `sparse`
/// or the folder itself (COLMAP).
pub fn detect_kind(path: &Path) -> Result<DataKind, DataError> {
    if path.is_file() && path.extension().is_some_and(|e| e == "json") {
        return Ok(DataKind::InstantNgp);
    }
    if !path.exists() {
        return Err(DataError::NotFound { path: path.to_path_buf() });
    }
    if ["train", "val", "test"].iter().any(|s| path.join(format!("transforms_{s}.json")).is_file()) {
        Ok(DataKind::Blender)
    } else if path.join("transforms.json").is_file() {
        Ok(DataKind::InstantNgp)
    } else if path.join("poses_bounds.npy").is_file() {
        Ok(DataKind::Llff)
    } else if colmap::find_model(path, "").is_ok() {
        Ok(DataKind::Colmap)
    } else {
        Err(DataError::UnknownLayout { path: path.to_path_buf() })
    }
}

/// Loads `split` of the scene of kind `kind` at `path` (the procedural scene ignores `path`),
/// as the files hold it (no wild transform).
pub fn load_scene(path: &Path, kind: DataKind, split: Split, data: &DataSection) -> Result<SceneSplit, DataError> {
    match kind {
        DataKind::Blender => blender::load_blender(path, split, data),
        DataKind::InstantNgp => instant_ngp::load_instant_ngp(path, split, data),
        DataKind::Llff => llff::load_llff(path, split, data),
        DataKind::Colmap => colmap::load_colmap(path, split, data),
        DataKind::Procedural => {
            let views = if split == Split::Train { data.views } else { data.val_views };
            let scene = ProceduralScene::default();
            Ok(if data.sky {
                scene.split_under_sky(split, views, data.image_size, &Sky::default(), data.background_color())
            } else {
                scene.split(split, views, data.image_size, data.background_color())
            })
        }
        DataKind::Image => Err(DataError::BadKey {
            path: path.to_path_buf(),
            message: "data.kind = \"image\" is a 2D image, not a posed scene".into(),
        }),
    }
}

/// Loads `split` of the scene `data` describes, the training split made wild when
/// `[data.wild] enabled` (val/test never are).
pub fn load_split(data: &DataSection, split: Split) -> Result<SceneSplit, DataError> {
    if data.path.is_empty() && !matches!(data.kind, DataKind::Procedural | DataKind::Image) {
        return Err(DataError::BadKey {
            path: "(config)".into(),
            message: format!("data.kind = \"{}\" needs data.path (the scene folder)", data.kind),
        });
    }
    let mut scene = load_scene(Path::new(&data.path), data.kind, split, data)?;
    if data.wild.enabled && split == Split::Train {
        make_wild(&mut scene, &data.wild)?;
    }
    if data.pose_noise.is_active() && split == Split::Train {
        crate::pose_noise::perturb_poses(&mut scene, &data.pose_noise);
    }
    Ok(scene)
}

/// The val split, or `None` when the scene has none (its files are absent).
pub fn load_val_split(data: &DataSection) -> Result<Option<SceneSplit>, DataError> {
    match load_split(data, Split::Val) {
        Ok(v) => Ok(Some(v)),
        Err(DataError::NotFound { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}
