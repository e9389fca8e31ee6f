//! What became of a run, judged from its own metrics and data, never from a number set by
//! hand per scene:
//!
//! - `diverged`: the divergence guard stopped it (`divergence.json`), it rolled back more than
//!   `max_rollbacks` times, or its final PSNR is not finite;
//! - `collapsed`: its final val PSNR is under `collapse_db` above the best constant image on the
//!   same pixels (`summary.json`'s `baseline_psnr`: lego's white background scores 9.5 dB), or
//!   below it, and it is no longer rising (under `rise_db` gained over the second half): a
//!   collapsed render is the background, and it holds still (the tiny quickstart at lr 3: 9.998
//!   dB at every validation);
//! - `slow`: as low, but still rising: the run has not collapsed, it has barely started, and
//!   the budget is too short to say more (NeRF at a tenth of its learning rate, 200 steps:
//!   10.74, 11.02, 11.21, 11.54 dB against a constant image's 10.71). A failure to fit within
//!   the budget, counted apart;
//! - `degraded`: its final val PSNR is more than `degrade_db` below its best validation: it
//!   learned, then lost it (NeRF-W at the paper's β_min once the transient head comes on);
//! - `stalled`: it gained less than `stall_db` over the second half of the run: of its steps
//!   under a step budget (so the verdict does not depend on the machine's load), of its
//!   training time under a time budget;
//! - `ok`: none of these;
//! - `error`: the fit failed for another reason (bad data, out of memory, killed); a resumed
//!   sweep runs it again.
//!
//! The checks apply in that order (a run the guard stopped is `diverged`, not an `error`): a
//! collapsed run has usually stalled too, and is called collapsed. A final PSNR alone cannot
//! tell a collapse from a slow start; the curve's second half can. A run that converged early
//! and then held still is `stalled` by this rule: set `stall_db = 0` where plateaus are
//! expected.

use serde::{Deserialize, Serialize};

/// The thresholds (`[outcomes]` in a sweep suite).
#[derive(Debug, Clone, Deserialize, Serialize, PartialEq)]
#[serde(deny_unknown_fields, default)]
pub struct Thresholds {
    /// dB above the constant-image baseline a final PSNR must reach not to be a collapse.
    pub collapse_db: f64,
    /// dB a run must gain over the second half of its training time not to have stalled.
    pub stall_db: f64,
    /// dB a run under `collapse_db` above the constant image must gain over the second half to
    /// be `slow` (still rising) rather than `collapsed`.
    pub rise_db: f64,
    /// dB below its best validation a run may end and not have degraded.
    pub degrade_db: f64,
    /// Rollbacks a run may take and still count as not diverged.
    pub max_rollbacks: usize,
}

impl Default for Thresholds {
    fn default() -> Self {
        Self { collapse_db: 1.0, stall_db: 0.5, rise_db: 0.1, degrade_db: 1.0, max_rollbacks: 1 }
    }
}

impl Thresholds {
    /// Why the thresholds are unusable, if they are.
    pub fn check(&self) -> Result<(), String> {
        let dbs = [
            ("collapse_db", self.collapse_db),
            ("stall_db", self.stall_db),
            ("rise_db", self.rise_db),
            ("degrade_db", self.degrade_db),
        ];
        match dbs.into_iter().find(|(_, v)| !(v.is_finite() && *v >= 0.0)) {
            Some((key, v)) => Err(format!("{key} = {v} must be ≥ 0")),
            None => Ok(()),
        }
    }
}

/// A run's outcome.
#[derive(Debug, Clone, Copy, Deserialize, Serialize, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[serde(rename_all = "lowercase")]
pub enum Outcome {
    Ok,
    Collapsed,
    Diverged,
    Degraded,
    Stalled,
    Slow,
    Error,
}

impl Outcome {
    pub const ALL: [Outcome; 7] = [
        Outcome::Ok,
        Outcome::Collapsed,
        Outcome::Diverged,
        Outcome::Degraded,
        Outcome::Stalled,
        Outcome::Slow,
        Outcome::Error,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Outcome::Ok => "ok",
            Outcome::Collapsed => "collapsed",
            Outcome::Diverged => "diverged",
            Outcome::Degraded => "degraded",
            Outcome::Stalled => "stalled",
            Outcome::Slow => "slow",
            Outcome::Error => "error",
        }
    }

    /// A failure of the method within the budget (not `ok`, not an `error` of the machinery).
    pub fn is_failure(self) -> bool {
        !matches!(self, Outcome::Ok | Outcome::Error)
    }
}

impl std::fmt::Display for Outcome {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What a finished (or failed) run left behind.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Evidence {
    /// The fit exited successfully.
    pub finished: bool,
    /// `divergence.json`'s reason, when the guard stopped it.
    pub divergence: Option<String>,
    /// The fit's last error line, when it failed.
    pub error: Option<String>,
    /// `(progress, val PSNR)` of every validation, in order; progress is the step under a step
    /// budget and the training seconds under a time budget.
    pub curve: Vec<(f64, f64)>,
    pub final_psnr: Option<f64>,
    pub baseline_psnr: Option<f64>,
    pub rollbacks: usize,
}

/// The verdict on one run, with the figures it rests on.
#[derive(Debug, Clone, PartialEq)]
pub struct Verdict {
    pub outcome: Outcome,
    /// One line saying why.
    pub detail: String,
    /// Val PSNR gained over the second half of the run (None with under two validations).
    pub second_half_gain: Option<f64>,
}

/// The PSNR gained from the validation nearest half the last validation's progress (step or
/// training time) to the last validation.
pub fn second_half_gain(curve: &[(f64, f64)]) -> Option<f64> {
    let (&(t_end, p_end), rest) = curve.split_last()?;
    let half = t_end / 2.0;
    let mid = rest.iter().min_by(|a, b| (a.0 - half).abs().total_cmp(&(b.0 - half).abs()))?;
    Some(p_end - mid.1)
}

/// Judges a run (see the module docs for the rules).
pub fn classify(e: &Evidence, t: &Thresholds) -> Verdict {
    let gain = second_half_gain(&e.curve);
    let verdict = |outcome, detail: String| Verdict { outcome, detail, second_half_gain: gain };
    if let Some(reason) = &e.divergence {
        return verdict(Outcome::Diverged, format!("stopped by the divergence guard: {reason}"));
    }
    if !e.finished {
        return verdict(Outcome::Error, e.error.clone().unwrap_or_else(|| "the fit failed".into()));
    }
    if e.rollbacks > t.max_rollbacks {
        return verdict(
            Outcome::Diverged,
            format!("rolled back {} times (max_rollbacks = {})", e.rollbacks, t.max_rollbacks),
        );
    }
    let Some(last) = e.final_psnr.or(e.curve.last().map(|p| p.1)) else {
        return verdict(Outcome::Error, "the run reports no PSNR".into());
    };
    if !last.is_finite() {
        return verdict(Outcome::Diverged, format!("final PSNR {last}"));
    }
    if let Some(b) = e.baseline_psnr.filter(|b| last - b < t.collapse_db) {
        return match gain {
            Some(g) if g >= t.rise_db => verdict(
                Outcome::Slow,
                format!("final {last:.2} dB, a constant image scores {b:.2} dB, {g:+.2} dB over the second half"),
            ),
            _ => verdict(Outcome::Collapsed, format!("final {last:.2} dB, a constant image scores {b:.2} dB")),
        };
    }
    let best = e.curve.iter().map(|p| p.1).filter(|p| p.is_finite()).fold(f64::NEG_INFINITY, f64::max);
    if best - last > t.degrade_db {
        return verdict(
            Outcome::Degraded,
            format!("final {last:.2} dB, {:.2} dB below its best ({best:.2})", best - last),
        );
    }
    match gain {
        Some(g) if g < t.stall_db => {
            verdict(Outcome::Stalled, format!("final {last:.2} dB, {g:+.2} dB over the second half"))
        }
        _ => verdict(Outcome::Ok, format!("final {last:.2} dB")),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Validations at log-spaced times, as the sweep asks for: budget/32 … budget.
    fn curve(psnr: &[f64]) -> Vec<(f64, f64)> {
        let n = psnr.len();
        psnr.iter().enumerate().map(|(i, &p)| (60.0 / 2f64.powi((n - 1 - i) as i32) + 0.01, p)).collect()
    }

    fn finished(psnr: &[f64], baseline: f64) -> Evidence {
        Evidence {
            finished: true,
            curve: curve(psnr),
            final_psnr: psnr.last().copied(),
            baseline_psnr: Some(baseline),
            ..Evidence::default()
        }
    }

    #[test]
    fn a_rising_curve_is_ok() {
        let v = classify(&finished(&[12.0, 15.0, 18.0, 21.0, 23.0, 24.5], 9.5), &Thresholds::default());
        assert_eq!(v.outcome, Outcome::Ok, "{v:?}");
        assert!((v.second_half_gain.unwrap() - 1.5).abs() < 1e-12);
    }

    #[test]
    fn a_curve_at_the_background_is_a_collapse_even_though_it_stalled() {
        // lego's white background: 9.5 dB; the run ends 0.9 dB above it.
        let v = classify(&finished(&[9.4, 9.6, 10.1, 10.3, 10.4, 10.4], 9.5), &Thresholds::default());
        assert_eq!(v.outcome, Outcome::Collapsed, "{v:?}");
        // 1.1 dB above it is no collapse, but flat over the second half: stalled.
        let v = classify(&finished(&[9.4, 9.6, 10.1, 10.3, 10.5, 10.6], 9.5), &Thresholds::default());
        assert_eq!(v.outcome, Outcome::Stalled, "{v:?}");
    }

    /// A step-budgeted curve: validations at steps 50, 100, 150, 200.
    fn by_steps(psnr: [f64; 4], baseline: f64) -> Evidence {
        let curve = [50.0, 100.0, 150.0, 200.0].into_iter().zip(psnr).collect();
        Evidence {
            finished: true,
            curve,
            final_psnr: Some(psnr[3]),
            baseline_psnr: Some(baseline),
            ..Evidence::default()
        }
    }

    #[test]
    fn a_run_near_the_constant_image_but_still_rising_is_slow_not_collapsed() {
        let t = Thresholds::default();
        // Plain NeRF on lego_100 at lr 5e-4 (seed 0, measured): +0.52 dB from step 100 to 200,
        // 0.83 dB above the best constant image.
        let v = classify(&by_steps([10.74, 11.02, 11.21, 11.54], 10.71), &t);
        assert_eq!(v.outcome, Outcome::Slow, "{v:?}");
        assert!((v.second_half_gain.unwrap() - 0.52).abs() < 1e-9, "{v:?}");
        assert!(Outcome::Slow.is_failure());
        // Rising from below the constant image (the tiny quickstart at lr 1e-4, measured: the
        // first renders are darker than any constant): slow too.
        assert_eq!(classify(&by_steps([6.31, 6.44, 6.62, 6.91], 10.78), &t).outcome, Outcome::Slow);
        // A real collapse is flat (the tiny quickstart at lr 3, measured): collapsed.
        assert_eq!(classify(&by_steps([9.998; 4], 10.78), &t).outcome, Outcome::Collapsed);
        // Above the constant image but gaining 0.09 dB (< rise_db): collapsed.
        assert_eq!(classify(&by_steps([11.3, 11.4, 11.45, 11.49], 10.71), &t).outcome, Outcome::Collapsed);
        // rise_db is a threshold like the others: at 0.6 dB the NeRF run is collapsed.
        let strict = Thresholds { rise_db: 0.6, ..Thresholds::default() };
        assert_eq!(classify(&by_steps([10.74, 11.02, 11.21, 11.54], 10.71), &strict).outcome, Outcome::Collapsed);
        assert!(Thresholds { rise_db: -0.1, ..Thresholds::default() }.check().is_err());
    }

    #[test]
    fn a_run_that_ends_well_below_its_best_validation_degraded() {
        let t = Thresholds::default();
        // Shaped like NeRF-W at β_min 0.03 after 100 static-only steps, where the transient
        // head comes on at step 100 (docs/results/sweeps.md: 19.5–19.8 dB at step 100, 11.6–19.6
        // at 150, 0.3–1.9 dB lower than at step 100 at 200).
        let v = classify(&by_steps([16.2, 19.5, 14.1, 17.6], 10.71), &t);
        assert_eq!(v.outcome, Outcome::Degraded, "{v:?}");
        assert!(v.detail.contains("1.90 dB below its best (19.50)"), "{v:?}");
        // 0.9 dB below its best: not degraded; -0.9 dB over the second half: stalled.
        assert_eq!(classify(&by_steps([16.2, 19.5, 14.1, 18.6], 10.71), &t).outcome, Outcome::Stalled);
        // A collapse is judged a collapse even though it fell from a better start.
        assert_eq!(classify(&by_steps([14.0, 9.3, 9.3, 9.3], 10.71), &t).outcome, Outcome::Collapsed);
        // degrade_db is a threshold like the others.
        let loose = Thresholds { degrade_db: 2.0, ..Thresholds::default() };
        assert_eq!(classify(&by_steps([16.2, 19.5, 14.1, 17.6], 10.71), &loose).outcome, Outcome::Stalled);
        assert!(Thresholds { degrade_db: f64::NAN, ..Thresholds::default() }.check().is_err());
        assert!(Outcome::Degraded.is_failure());
    }

    #[test]
    fn the_second_half_is_measured_from_the_validation_nearest_half_time() {
        // The validation at budget/2 (30.01 s) against the last (60.01 s): +0.4 dB < 0.5.
        let v = classify(&finished(&[12.0, 15.0, 18.0, 20.0, 22.0, 22.4], 9.5), &Thresholds::default());
        assert_eq!(v.outcome, Outcome::Stalled, "{v:?}");
        assert!((v.second_half_gain.unwrap() - 0.4).abs() < 1e-12);
        // stall_db = 0 turns the check off.
        let t = Thresholds { stall_db: 0.0, ..Thresholds::default() };
        assert_eq!(classify(&finished(&[12.0, 15.0, 18.0, 20.0, 22.0, 22.4], 9.5), &t).outcome, Outcome::Ok);
        // One validation: nothing to compare, so not stalled.
        assert_eq!(second_half_gain(&[(60.0, 20.0)]), None);
    }

    #[test]
    fn the_guard_and_rollbacks_make_a_divergence_and_other_failures_an_error() {
        let t = Thresholds::default();
        let guard = Evidence { divergence: Some("the loss is NaN".into()), ..Evidence::default() };
        assert_eq!(classify(&guard, &t).outcome, Outcome::Diverged);
        let once = Evidence { rollbacks: 1, ..finished(&[12.0, 20.0, 24.0], 9.5) };
        assert_eq!(classify(&once, &t).outcome, Outcome::Ok);
        let twice = Evidence { rollbacks: 2, ..once.clone() };
        assert_eq!(classify(&twice, &t).outcome, Outcome::Diverged);
        let nan = Evidence { final_psnr: Some(f64::NAN), ..once };
        assert_eq!(classify(&nan, &t).outcome, Outcome::Diverged);
        let crash = Evidence { error: Some("error: cannot read lego".into()), ..Evidence::default() };
        let v = classify(&crash, &t);
        assert_eq!((v.outcome, v.detail.as_str()), (Outcome::Error, "error: cannot read lego"));
        assert!(!Outcome::Error.is_failure() && Outcome::Stalled.is_failure());
    }
}
