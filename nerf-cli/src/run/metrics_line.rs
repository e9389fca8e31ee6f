//! One line of `metrics.jsonl`.

use nerf_core::train::StepReport;
use serde_json::json;

/// The JSON line of a logged step: `step`, `elapsed_s`, `loss`, `psnr`, `lr`, `rays_per_s`
/// (ray-based models) or `samples_per_s` (pixels), and `val_psnr`/`val_ssim` when validation
/// ran.
pub fn metrics_line(r: &StepReport, rays: bool) -> serde_json::Value {
    let mut line = json!({
        "step": r.step, "elapsed_s": r.elapsed_s, "loss": r.loss, "psnr": r.psnr, "lr": r.lr,
    });
    line[if rays { "rays_per_s" } else { "samples_per_s" }] = json!(r.samples_per_s);
    if let Some(v) = r.val_psnr {
        line["val_psnr"] = json!(v);
    }
    if let Some(v) = r.val_ssim {
        line["val_ssim"] = json!(v);
    }
    line
}
