//! What pose refinement (`[train.pose]`) did, for `summary.json` (`pose`) and `RUN/poses.json`
//! (one entry per training image): each image's correction as a rotation in degrees and a
//! translation in scene units, and the corrections themselves (`omega`: axis-angle radians,
//! `tau`: scene units; the mean-free values the fit used, `models/camera_opt`).

use nerf_core::models::SceneModel;
use nerf_core::models::camera_opt::PoseCorrections;
use nerf_data::SceneSplit;
use serde::{Deserialize, Serialize};

/// The file the per-image corrections are written to.
pub const POSES_FILE: &str = "poses.json";

/// The corrections in numbers.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseSummary {
    pub images: usize,
    pub mean_rotation_deg: f64,
    pub max_rotation_deg: f64,
    pub mean_translation: f64,
    pub max_translation: f64,
}

/// One training image's correction.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseEntry {
    pub image: String,
    pub rotation_deg: f64,
    pub translation: f64,
    pub omega: [f64; 3],
    pub tau: [f64; 3],
}

/// The report of `model`'s pose corrections for its training split `train`, if it has any.
pub fn pose_report(model: &SceneModel, train: &SceneSplit) -> Option<(PoseSummary, Vec<PoseEntry>)> {
    let pose = model.ngp()?.pose.as_ref()?;
    let values = pose.effective_host();
    let entries: Vec<PoseEntry> = values
        .iter()
        .enumerate()
        .map(|(i, c)| {
            let (rotation_deg, translation) = PoseCorrections::magnitude(c);
            PoseEntry {
                image: train.frames.get(i).map_or_else(|| format!("#{i}"), |f| f.name.clone()),
                rotation_deg,
                translation,
                omega: [c[0], c[1], c[2]],
                tau: [c[3], c[4], c[5]],
            }
        })
        .collect();
    let n = entries.len().max(1) as f64;
    let summary = PoseSummary {
        images: entries.len(),
        mean_rotation_deg: entries.iter().map(|e| e.rotation_deg).sum::<f64>() / n,
        max_rotation_deg: entries.iter().map(|e| e.rotation_deg).fold(0.0, f64::max),
        mean_translation: entries.iter().map(|e| e.translation).sum::<f64>() / n,
        max_translation: entries.iter().map(|e| e.translation).fold(0.0, f64::max),
    };
    Some((summary, entries))
}

impl PoseSummary {
    /// The line the fit prints.
    pub fn report_line(&self) -> String {
        format!(
            "pose: {} training cameras corrected by {:.3}° (max {:.3}°) and {:.4} (max {:.4}) scene units on average \
             ({POSES_FILE} lists each)",
            self.images, self.mean_rotation_deg, self.max_rotation_deg, self.mean_translation, self.max_translation
        )
    }
}
