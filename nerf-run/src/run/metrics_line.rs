//! One line of `metrics.jsonl`, typed: written by `fit` (and `stereo`), read by the resume's
//! truncation, the bench, the sweep's outcome rules and, through the same file, the viewer's
//! curves. The PyTorch reference (`bench/reference/nerf_reference.py`) writes the same keys.

use std::path::Path;

use nerf_core::train::StepReport;
use serde::{Deserialize, Deserializer, Serialize};

/// A logged step. The fields are in the order they are written (alphabetical, as the file has
/// always had them); a value that is not a finite number is written as `null` and read back as
/// NaN, and a key a writer left out reads as NaN (numbers) or `None`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct MetricsLine {
    /// Training seconds so far (validation excluded).
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub elapsed_s: f64,
    /// The step's training loss.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub loss: f64,
    /// The step's learning rate.
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub lr: f64,
    /// PSNR of the step's batch (dB).
    #[serde(default = "nan", deserialize_with = "nan_if_null")]
    pub psnr: f64,
    /// Rays per training second (the ray-based models).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rays_per_s: Option<f64>,
    /// Scene fits: field evaluations per training ray since the previous line.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples_per_ray: Option<f64>,
    /// Pixels per training second (the image fit).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub samples_per_s: Option<f64>,
    /// Steps done.
    pub step: u64,
    /// Validation PSNR (dB), on the steps that validated.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_psnr: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_ssim: Option<f64>,
}

fn nan() -> f64 {
    f64::NAN
}

fn nan_if_null<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

impl MetricsLine {
    /// The line of a logged step; `rays` says whether its throughput is rays (a scene) or
    /// pixels (an image fit) per second.
    pub fn from_report(r: &StepReport, rays: bool) -> Self {
        let per_s = Some(r.samples_per_s);
        Self {
            elapsed_s: r.elapsed_s,
            loss: r.loss,
            lr: r.lr,
            psnr: r.psnr,
            rays_per_s: per_s.filter(|_| rays),
            samples_per_s: per_s.filter(|_| !rays),
            samples_per_ray: r.samples_per_ray,
            step: r.step as u64,
            val_psnr: r.val_psnr,
            val_ssim: r.val_ssim,
        }
    }

    /// Samples (rays or pixels) per training second, whichever the line has.
    pub fn throughput(&self) -> Option<f64> {
        self.samples_per_s.or(self.rays_per_s)
    }

    /// The line as JSON, as `metrics.jsonl` holds it (one line, no newline).
    pub fn to_json(&self) -> String {
        serde_json::to_string(self).unwrap_or_default()
    }
}

/// The lines of `dir/metrics.jsonl` that parse, in file order (none if the file is missing).
pub fn read_metrics(dir: &Path) -> Vec<MetricsLine> {
    let Ok(text) = std::fs::read_to_string(dir.join("metrics.jsonl")) else { return Vec::new() };
    text.lines().filter_map(|l| serde_json::from_str(l).ok()).collect()
}

/// Drops the lines of `metrics.jsonl` past `step` (a crash after the last checkpoint logged
/// steps that the resume runs again), so the file stays one line per step, in order. Returns
/// how many lines it dropped.
pub fn truncate_metrics(run: &Path, step: usize) -> anyhow::Result<usize> {
    let path = run.join("metrics.jsonl");
    let Ok(text) = std::fs::read_to_string(&path) else { return Ok(0) };
    let keep = |line: &str| serde_json::from_str::<MetricsLine>(line).is_ok_and(|m| m.step as usize <= step);
    let kept: Vec<&str> = text.lines().filter(|l| keep(l)).collect();
    let dropped = text.lines().count() - kept.len();
    if dropped == 0 {
        return Ok(0);
    }
    let mut out = kept.join("\n");
    if !out.is_empty() {
        out.push('\n');
    }
    nerf_data::atomic_write(&path, out.as_bytes())?;
    Ok(dropped)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn report(val: Option<f64>) -> StepReport {
        StepReport {
            step: 25,
            total_steps: 500,
            elapsed_s: 1.5,
            loss: 0.01,
            psnr: 20.0,
            lr: 5e-3,
            val_psnr: val,
            val_ssim: val.map(|_| 0.9),
            samples_per_s: 1024.0,
            samples_per_ray: None,
        }
    }

    /// The bytes the untyped writer (`serde_json::json!`, whose maps sort their keys) wrote, so
    /// that a run's `metrics.jsonl` is the same as before the line was typed.
    #[test]
    fn the_line_is_written_as_the_untyped_writer_wrote_it() {
        let line = MetricsLine::from_report(&report(Some(25.5)), true).to_json();
        let want = concat!(
            r#"{"elapsed_s":1.5,"loss":0.01,"lr":0.005,"psnr":20.0,"rays_per_s":1024.0,"#,
            r#""step":25,"val_psnr":25.5,"val_ssim":0.9}"#
        );
        assert_eq!(line, want);
        let mut untyped = serde_json::json!({ "step": 25, "elapsed_s": 1.5, "loss": 0.01, "psnr": 20.0, "lr": 5e-3 });
        untyped["samples_per_s"] = serde_json::json!(1024.0);
        assert_eq!(MetricsLine::from_report(&report(None), false).to_json(), untyped.to_string());
    }

    #[test]
    fn lines_read_back_with_missing_keys_and_nulls() {
        let written = MetricsLine::from_report(&report(Some(25.5)), true);
        let back: MetricsLine = serde_json::from_str(&written.to_json()).expect("read back");
        assert_eq!(back, written);
        // An infinite PSNR (a zero loss) is written as null and read as NaN; a reader that
        // writes fewer keys (the sweep's test lines, other tools) still parses.
        let inf = MetricsLine { psnr: f64::INFINITY, ..written.clone() };
        let back: MetricsLine = serde_json::from_str(&inf.to_json()).expect("null");
        assert!(back.psnr.is_nan() && inf.to_json().contains(r#""psnr":null"#));
        let few: MetricsLine = serde_json::from_str(r#"{"step":3,"elapsed_s":0.5,"val_psnr":12.0}"#).expect("few");
        assert_eq!((few.step, few.elapsed_s, few.val_psnr), (3, 0.5, Some(12.0)));
        assert!(few.loss.is_nan() && few.throughput().is_none());
        assert!(serde_json::from_str::<MetricsLine>(r#"{"elapsed_s":0.5}"#).is_err(), "a line needs its step");
    }
}
