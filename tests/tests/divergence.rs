//! Every trainer honours both documented divergence modes (`train.divergence`, configs/README.md):
//! `"stop"` ends the fit with `FitError::Diverged` at the first non-finite loss or gradient;
//! `"rollback"` goes back to the last good state with the learning rate halved, three times,
//! then stops with the same error at an eighth of the learning rate. (The scene trainer's
//! modes are tested through `nerf-cli fit` in nerf-cli/tests/scene_cli.rs.) The oracle is the
//! halving itself: the error's learning rate is the schedule's times 2⁻ʳ after r rollbacks.

use std::ops::ControlFlow;

use burn::prelude::*;
use nerf_core::config::{RunConfig, load_config};
use nerf_core::train::{FitError, ImageEvent, fit_image, fit_stereo};
use nerf_tests::repo_root;

/// A learning rate that overflows the weights' products within a few steps.
const LR: &str = "train.lr=1e12";

fn config(preset: &str, sets: &[&str]) -> RunConfig {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    load_config(&repo_root().join(preset), &sets).expect("preset").config
}

/// The image fit under `policy`: its error and the rollbacks it reported `(at, to, scale)`.
fn image_fit(policy: &str) -> (FitError, Vec<(usize, usize, f64)>, RunConfig) {
    let c = config(
        "configs/image-pe.toml",
        &[
            "data.image_size=16",
            LR,
            "train.lr_final_ratio=1.0",
            "train.steps=60",
            "train.checkpoint_every=2",
            "eval.every=0",
            &format!("train.divergence=\"{policy}\""),
        ],
    );
    let target = nerf_data::procedural_image(c.data.image_size);
    let mut rollbacks = Vec::new();
    let e = fit_image(&c, &target, &Device::flex(), &mut |event| {
        if let ImageEvent::Rollback { at_step, to_step, lr_scale, .. } = event {
            rollbacks.push((at_step, to_step, lr_scale));
        }
        ControlFlow::Continue(())
    })
    .expect_err("lr = 1e12 diverges");
    (e, rollbacks, c)
}

#[test]
fn the_image_trainer_stops_at_the_first_divergence_under_stop() {
    let (e, rollbacks, c) = image_fit("stop");
    let FitError::Diverged { step, lr, reason } = e else { panic!("not a divergence: {e:?}") };
    assert!(rollbacks.is_empty());
    assert!(step < 60, "step {step}");
    assert_eq!(lr, c.train.lr, "the schedule's rate, unscaled (ratio 1)");
    assert!(reason.contains("not finite") || reason.contains("loss is"), "{reason}");
}

#[test]
fn the_image_trainer_rolls_back_three_times_halving_the_rate_then_stops() {
    let (e, rollbacks, c) = image_fit("rollback");
    let FitError::Diverged { lr, .. } = e else { panic!("not a divergence: {e:?}") };
    let scales: Vec<f64> = rollbacks.iter().map(|r| r.2).collect();
    assert_eq!(scales, [0.5, 0.25, 0.125], "{rollbacks:?}");
    for (at, to, _) in &rollbacks {
        assert!(to < at && to % 2 == 0, "back to a checkpointed step (every 2): {rollbacks:?}");
    }
    assert_eq!(lr, c.train.lr * 0.125, "the fourth divergence runs at an eighth of the rate");
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn the_stereo_trainer_honours_both_modes() {
    let fern = repo_root().join("../shared/data/nerf_llff_data/fern");
    let run = |policy: &str| {
        let mut c = config(
            "configs/fern-stereo.toml",
            &[
                LR,
                "train.lr_final_ratio=1.0",
                "train.steps=40",
                "train.checkpoint_every=1",
                "train.batch_size=64",
                &format!("train.divergence=\"{policy}\""),
            ],
        );
        c.data.path = fern.display().to_string();
        let train = nerf_data::load_split(&c.data, nerf_data::Split::Train).expect("fern");
        let e = fit_stereo(&c, &train, None, &Device::flex(), &mut |_| {}).expect_err("lr = 1e12 diverges");
        let FitError::Diverged { lr, .. } = e else { panic!("{policy}: not a divergence: {e:?}") };
        (lr, c.train.lr)
    };
    let (lr, base) = run("stop");
    assert_eq!(lr, base);
    let (lr, base) = run("rollback");
    assert_eq!(lr, base * 0.125, "three rollbacks before the error");
}
