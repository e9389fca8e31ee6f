//! What COLMAP's mapper made: the models in `sparse/N`, of which the one with the most
//! registered images is kept as `sparse/0` (the loader's default) and the others reported and
//! removed; the input images none of the kept model holds are named. Then the capture is
//! loaded as `data.kind = "colmap"` loads it, so a capture `process` finishes is one `fit` reads.

use std::path::Path;

use anyhow::{Context, Result, bail};
use nerf_data::formats::colmap::{ModelFiles, read_model};
use nerf_data::{DataKind, DataSection, Split, load_split};

/// The kept model, in numbers.
#[derive(Debug, Clone, PartialEq)]
pub struct KeptModel {
    pub registered: usize,
    pub points: usize,
    /// Input images not in the kept model, by name.
    pub unregistered: Vec<String>,
    /// Registered images of each model removed, largest first.
    pub other_models: Vec<usize>,
}

/// Keeps the largest model under `sparse` as `sparse/0` (see the module doc). `names`: the
/// images given to COLMAP; `pairs`: the matched pairs the mapper saw, for the error when no
/// model was made.
pub fn keep_largest(sparse: &Path, names: &[String], pairs: Option<usize>) -> Result<KeptModel> {
    let mut models = Vec::new();
    for entry in std::fs::read_dir(sparse).with_context(|| format!("reading {}", sparse.display()))? {
        let dir = entry?.path();
        let numbered = dir.file_name().and_then(|n| n.to_str()).is_some_and(|n| n.parse::<u32>().is_ok());
        if let Some(files) = ModelFiles::at(&dir).filter(|_| numbered) {
            let model = read_model(&files)?;
            models.push((model.images.len(), dir, model));
        }
    }
    // Most images first; among equals, the lowest folder number (COLMAP's first model).
    models.sort_by(|a, b| b.0.cmp(&a.0).then(a.1.cmp(&b.1)));
    let Some((registered, best_dir, best)) = models.first() else {
        let matched = pairs.map_or(String::new(), |p| format!(" ({p} image pairs matched)"));
        bail!(
            "COLMAP registered no images into a model{matched}: the photos do not overlap enough, or are \
             too few, too blurred or too uniform (see docs/capture.md, \"When registration fails\")"
        );
    };
    let registered_names: std::collections::BTreeSet<&str> = best.images.iter().map(|i| i.name.as_str()).collect();
    let unregistered = names.iter().filter(|n| !registered_names.contains(n.as_str())).cloned().collect();
    let points = best.points.len();
    let registered = *registered;
    let other_models = models[1..].iter().map(|m| m.0).collect();
    let zero = sparse.join("0");
    if *best_dir != zero {
        let parked = sparse.join("kept");
        std::fs::rename(best_dir, &parked)?;
        if zero.exists() {
            std::fs::remove_dir_all(&zero)?;
        }
        std::fs::rename(&parked, &zero)?;
    }
    for (_, dir, _) in &models[1..] {
        if *dir != zero && dir.exists() {
            std::fs::remove_dir_all(dir)?;
        }
    }
    Ok(KeptModel { registered, points, unregistered, other_models })
}

/// Loads the capture at `root` with the loader's defaults for `data.kind = "colmap"`; returns
/// the frames of its train and val splits.
pub fn check_loads(root: &Path) -> Result<usize> {
    let data = DataSection { kind: DataKind::Colmap, path: root.display().to_string(), ..DataSection::default() };
    let mut frames = 0;
    for split in [Split::Train, Split::Val] {
        let s = load_split(&data, split).context("the capture COLMAP made does not load")?;
        frames += s.frames.len();
    }
    Ok(frames)
}
