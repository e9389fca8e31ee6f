//! The indicatif progress bar: step, loss, train PSNR, validation PSNR, steps/s, rays/s (or
//! pixels/s for image fits), ETA.

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use nerf_core::train::StepReport;

/// A progress bar over training steps; hidden with `quiet`.
#[derive(Debug)]
pub struct Progress {
    bar: ProgressBar,
    unit: &'static str,
}

impl Progress {
    /// A bar over `total` steps; `unit` names the samples (`"rays"` or `"pixels"`).
    pub fn new(total: usize, quiet: bool, unit: &'static str) -> Self {
        let bar = ProgressBar::new(total as u64);
        if quiet {
            bar.set_draw_target(ProgressDrawTarget::hidden());
        }
        let style = ProgressStyle::with_template("{elapsed_precise} [{bar:30}] {pos}/{len} {msg} ETA {eta}")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> ");
        bar.set_style(style);
        Self { bar, unit }
    }

    pub fn update(&self, r: &StepReport) {
        let steps_per_s = r.step as f64 / r.elapsed_s.max(1e-9);
        let val = r.val_psnr.map(|v| format!(" val {v:.2} dB")).unwrap_or_default();
        self.bar.set_position(r.step as u64);
        self.bar.set_message(format!(
            "loss {:.5} psnr {:.2} dB{val} {steps_per_s:.1} steps/s {:.0} {}/s",
            r.loss, r.psnr, r.samples_per_s, self.unit
        ));
    }

    /// Prints a line above the bar.
    pub fn println(&self, line: &str) {
        if self.bar.is_hidden() {
            eprintln!("{line}");
        } else {
            self.bar.println(line);
        }
    }

    pub fn finish(&self) {
        self.bar.finish_and_clear();
    }
}
