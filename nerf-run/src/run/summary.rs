//! `summary.json`: the typed record of a finished run (fields of the CLI contract and more).

use nerf_core::config::RunConfig;
use nerf_core::train::SceneFit;
use nerf_data::SceneSplit;
use serde::{Deserialize, Serialize};

/// The contents of `summary.json`.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct Summary {
    pub backend: String,
    pub steps: usize,
    pub train_seconds: f64,
    /// Seconds spent on validation renders (not in `train_seconds`).
    pub eval_seconds: f64,
    /// The last validation PSNR (dB, 8-bit round trip, on the validation pixels).
    pub final_psnr: f64,
    /// Image fits: PSNR on the training pixels (equal to `final_psnr` without a holdout).
    pub train_psnr: Option<f64>,
    pub train_pixels: usize,
    pub val_pixels: usize,
    pub final_ssim: Option<f64>,
    /// PSNR of the best constant image on the same validation pixels: what a fit that learned
    /// nothing (a collapse to the background) scores. Absent without validation pixels.
    #[serde(default)]
    pub baseline_psnr: Option<f64>,
    /// Divergence-guard rollbacks (`train.divergence = "rollback"`) in this process.
    #[serde(default)]
    pub rollbacks: usize,
    pub params: usize,
    /// Training samples per second (pixels for an image fit).
    pub samples_per_s: f64,
    /// Rays per second, for ray-based models.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub rays_per_s: Option<f64>,
    /// `"steps"` or `"max_seconds"`.
    pub stopped_by: String,
    pub data_kind: String,
    pub data_path: String,
    pub width: usize,
    pub height: usize,
    /// Peak resident memory of the process (MiB), where the OS reports it.
    pub peak_rss_mib: Option<f64>,
    /// FNV-1a hash of the resolved config (hex).
    pub config_hash: String,
    pub nerf_cli_version: String,
    /// NGP runs: what the scene used of the model.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ngp: Option<NgpSummary>,
    /// Pose refinement's corrections (`[train.pose]`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose: Option<crate::run::pose_report::PoseSummary>,
}

/// The NGP part of a summary: the chosen sizes and what the scene used of them.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
pub struct NgpSummary {
    /// Field evaluations (with gradients) per training ray, over this process's steps (since
    /// the resume, for a resumed run).
    pub samples_per_ray: f64,
    pub grid_cells: usize,
    pub occupied_cells: usize,
    /// Cells no training camera sees (`model.ngp.cull_unseen`; never occupied).
    #[serde(default)]
    pub unseen_cells: usize,
    /// Hash table rows per level, and those touched by points in occupied cells.
    pub table_rows: Vec<usize>,
    pub used_rows: Vec<usize>,
}

impl NgpSummary {
    /// The line a fit prints at its end: samples per ray, the grid's and (for a hash grid) the
    /// table's use.
    pub fn report_line(&self) -> String {
        let (rows, used) = (self.table_rows.iter().sum::<usize>(), self.used_rows.iter().sum::<usize>());
        let table = if rows == 0 {
            String::new()
        } else {
            format!(
                "; {used} of {rows} table rows used ({:.1} %; per level {:?} of {:?})",
                100.0 * used as f64 / rows as f64,
                self.used_rows,
                self.table_rows
            )
        };
        format!(
            "ngp: {:.1} samples per ray; {} of {} grid cells occupied ({:.1} %; {} seen by no training camera){table}",
            self.samples_per_ray,
            self.occupied_cells,
            self.grid_cells,
            100.0 * self.occupied_cells as f64 / self.grid_cells.max(1) as f64,
            self.unseen_cells,
        )
    }
}

impl Summary {
    /// A summary of a run of `config` with the fields every run shares filled in (backend,
    /// data, config hash, version, peak memory so far) and the trainer's figures left at zero
    /// for the caller to set: `Summary { steps, .., ..Summary::for_run(config) }`.
    /// The summary of a finished scene fit of `config` on `train` (validated on `val`).
    pub fn for_scene_fit(config: &RunConfig, fit: &SceneFit, train: &SceneSplit, val: Option<&SceneSplit>) -> Self {
        let (w, h) = train.frames.first().map_or((0, 0), |f| (f.image.width, f.image.height));
        Self {
            steps: fit.state.step,
            train_seconds: fit.train_seconds,
            eval_seconds: fit.eval_seconds,
            final_psnr: fit.final_psnr,
            train_pixels: train.num_rays(),
            val_pixels: val.map_or(0, |v| v.num_rays()),
            final_ssim: fit.final_ssim,
            baseline_psnr: fit.baseline_psnr,
            rollbacks: fit.rollbacks,
            params: fit.params,
            samples_per_s: fit.rays_per_s,
            rays_per_s: Some(fit.rays_per_s),
            stopped_by: fit.stop.to_string(),
            width: w,
            height: h,
            ngp: fit.state.model.ngp().map(|m| {
                let u = m.usage();
                NgpSummary {
                    samples_per_ray: fit.samples_per_ray,
                    grid_cells: u.grid_cells,
                    occupied_cells: u.occupied_cells,
                    unseen_cells: u.unseen_cells,
                    table_rows: u.table_rows,
                    used_rows: u.used_rows,
                }
            }),
            pose: crate::run::pose_report::pose_report(&fit.state.model, train).map(|(s, _)| s),
            ..Self::for_run(config)
        }
    }

    pub fn for_run(config: &RunConfig) -> Self {
        let data_path = match (config.data.path.is_empty(), config.model.kind.is_scene()) {
            (false, _) => config.data.path.clone(),
            (true, true) => "(procedural scene)".into(),
            (true, false) => "(embedded procedural image)".into(),
        };
        Self {
            backend: config.backend.to_string(),
            steps: 0,
            train_seconds: 0.0,
            eval_seconds: 0.0,
            final_psnr: f64::NAN,
            train_psnr: None,
            train_pixels: 0,
            val_pixels: 0,
            final_ssim: None,
            baseline_psnr: None,
            rollbacks: 0,
            params: 0,
            samples_per_s: 0.0,
            rays_per_s: None,
            stopped_by: String::new(),
            data_kind: config.data.kind.to_string(),
            data_path,
            width: 0,
            height: 0,
            peak_rss_mib: crate::peak_memory::peak_rss_mib(),
            config_hash: config.hash_hex(),
            nerf_cli_version: env!("CARGO_PKG_VERSION").into(),
            ngp: None,
            pose: None,
        }
    }
}
