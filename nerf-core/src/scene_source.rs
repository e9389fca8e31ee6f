//! The scene a config's `[data]` section names, loaded for one split.

use std::path::Path;

use nerf_data::{DataError, LoadOptions, ProceduralScene, SceneFormat, SceneSplit, Split, load_scene, make_wild};

use crate::Background;
use crate::config::{DataKind, DataSection};

/// The compositing colour of a background setting (random backgrounds are white at
/// evaluation; training draws its own per ray).
pub fn background_color(b: Background) -> [f32; 3] {
    match b {
        Background::White | Background::Random => [1.0; 3],
        Background::Black => [0.0; 3],
        Background::Color(c) => c,
    }
}

/// The loader options of a `[data]` section.
pub fn load_options(data: &DataSection) -> LoadOptions {
    LoadOptions {
        background: background_color(data.background),
        downscale: data.downscale,
        skip_missing: data.skip_missing,
        holdout_every: data.holdout_every,
        holdout_outer: data.holdout_outer,
        llff_factor: data.llff_factor,
        ndc: data.ndc,
    }
}

/// Loads `split` of the scene `data` describes, the training split made wild when
/// `[data.wild] enabled` (val/test never are). `image` data is not a scene.
pub fn load_scene_split(data: &DataSection, split: Split) -> Result<SceneSplit, DataError> {
    let mut scene = load_clean_split(data, split)?;
    if data.wild.enabled && split == Split::Train {
        make_wild(&mut scene, &data.wild.options())?;
    }
    Ok(scene)
}

/// The val split, or `None` when the scene has none (its files are absent).
pub fn load_val_split(data: &DataSection) -> Result<Option<SceneSplit>, DataError> {
    match load_scene_split(data, Split::Val) {
        Ok(v) => Ok(Some(v)),
        Err(DataError::NotFound { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// `split` as the files (or the procedural scene) hold it.
fn load_clean_split(data: &DataSection, split: Split) -> Result<SceneSplit, DataError> {
    let options = load_options(data);
    let format = match data.kind {
        DataKind::Procedural => {
            let views = if split == Split::Train { data.views } else { data.val_views };
            return Ok(ProceduralScene::default().split(split, views, data.image_size, options.background));
        }
        DataKind::Blender => SceneFormat::Blender,
        DataKind::InstantNgp => SceneFormat::InstantNgp,
        DataKind::Llff => SceneFormat::Llff,
        DataKind::Image => {
            return Err(DataError::BadKey {
                path: data.path.clone().into(),
                message: "data.kind = \"image\" is a 2D image, not a posed scene".into(),
            });
        }
    };
    if data.path.is_empty() {
        return Err(DataError::BadKey {
            path: "(config)".into(),
            message: format!("data.kind = \"{}\" needs data.path (the scene folder)", data.kind.name()),
        });
    }
    load_scene(Path::new(&data.path), format, split, &options)
}
