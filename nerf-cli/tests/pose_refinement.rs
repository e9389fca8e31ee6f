//! Pose refinement (`[train.pose]`) on lego_100 with its training poses perturbed by
//! `[data.pose_noise]` (2° about a random axis and 2 % of the scene box's side, per image,
//! seeded): refinement recovers most of the PSNR the noise costs on the val views (scored
//! with their poses as given), shrinks the pose error, and costs little on true poses.

mod common;

use std::path::{Path, PathBuf};

use common::{cli, configs, ok, read_summary, s};
use nerf_data::alignment::rotation_angle_deg;
use nerf_data::{DataKind, DataSection, PoseNoise, Split, load_split};

/// Steps of each fit: enough for lego_100 to pass 25 dB on true poses.
const STEPS: &str = "train.steps=600";
const NOISE_DEG: f64 = 2.0;

fn lego() -> PathBuf {
    configs().join("../../shared/data/nerf_synthetic/lego_100")
}

fn fit(out: &Path, noise: f64, refine: bool) -> f64 {
    let mut args = vec![
        "fit".to_string(),
        "--config".into(),
        s(&configs().join("lego-ngp.toml")).into(),
        "--out".into(),
        s(out).into(),
        "--quiet".into(),
    ];
    let sets = [
        STEPS.to_string(),
        "train.max_seconds=0".into(),
        "eval.every=0".into(),
        "eval.val_images=6".into(),
        format!("data.path=\"{}\"", s(&lego())),
        format!("data.pose_noise.rotation_deg={}", if noise > 0.0 { NOISE_DEG } else { 0.0 }),
        format!("data.pose_noise.translation={noise}"),
        format!("train.pose.enabled={refine}"),
    ];
    for set in sets {
        args.extend(["--set".into(), set]);
    }
    let args: Vec<&str> = args.iter().map(String::as_str).collect();
    ok(&cli(&args));
    read_summary(out).final_psnr
}

/// Rotation (degrees) and centre (scene units) errors of each training camera against the
/// true poses, as `poses` (`None`: the noisy poses as loaded) corrects them.
fn pose_errors(translation: f64, poses: Option<&Path>) -> (f64, f64) {
    let data = |noise: PoseNoise| DataSection {
        kind: DataKind::Blender,
        path: s(&lego()).into(),
        pose_noise: noise,
        ..DataSection::default()
    };
    let truth = load_split(&data(PoseNoise::default()), Split::Train).expect("lego");
    let noisy =
        load_split(&data(PoseNoise { rotation_deg: NOISE_DEG, translation, seed: 0 }), Split::Train).expect("lego");
    let corrections: Vec<serde_json::Value> = match poses {
        Some(p) => serde_json::from_slice(&std::fs::read(p).expect("poses.json")).expect("json"),
        None => Vec::new(),
    };
    let (mut rot, mut centre) = (0.0, 0.0);
    for (i, (t, n)) in truth.frames.iter().zip(&noisy.frames).enumerate() {
        let r = |m: [[f32; 4]; 3]| [0, 1, 2].map(|a| [0, 1, 2].map(|b| f64::from(m[a][b])));
        let c = |m: [[f32; 4]; 3]| [0, 1, 2].map(|a| f64::from(m[a][3]));
        let (mut rn, mut cn) = (r(n.camera.c2w), c(n.camera.c2w));
        if let Some(e) = corrections.get(i) {
            let v = |key: &str| [0, 1, 2].map(|k| e[key][k].as_f64().expect("number"));
            let (w, tau) = (v("omega"), v("tau"));
            let angle = (w[0] * w[0] + w[1] * w[1] + w[2] * w[2]).sqrt();
            if angle > 0.0 {
                let rw = nerf_data::axis_angle(w.map(|x| x / angle), angle);
                rn = nerf_data::alignment::mat_mul(rw, rn);
            }
            cn = [0, 1, 2].map(|k| cn[k] + tau[k]);
        }
        rot += rotation_angle_deg(r(t.camera.c2w), rn);
        let ct = c(t.camera.c2w);
        centre += (0..3).map(|k| (cn[k] - ct[k]).powi(2)).sum::<f64>().sqrt();
    }
    let n = truth.frames.len() as f64;
    (rot / n, centre / n)
}

#[test]
#[cfg_attr(nerf_no_data, ignore = "../shared/data is absent")]
fn refinement_recovers_perturbed_poses_and_keeps_true_ones() {
    let dir = common::scratch("pose", "lego");
    // 2 % of the scene box's longest side.
    let train = load_split(
        &DataSection { kind: DataKind::Blender, path: s(&lego()).into(), ..DataSection::default() },
        Split::Train,
    )
    .expect("lego");
    let side = (0..3).map(|a| train.scene_box.max[a] - train.scene_box.min[a]).fold(0.0f32, f32::max);
    let shift = 0.02 * f64::from(side);
    let truth = fit(&dir.join("true"), 0.0, false);
    let noisy = fit(&dir.join("noisy"), shift, false);
    let refined = fit(&dir.join("refined"), shift, true);
    let true_refined = fit(&dir.join("true-refined"), 0.0, true);
    let before = pose_errors(shift, None);
    let after = pose_errors(shift, Some(&dir.join("refined/poses.json")));
    let recovered = (refined - noisy) / (truth - noisy);
    eprintln!(
        "lego_100, {STEPS}: true {truth:.2} dB, noisy {noisy:.2}, noisy + refinement {refined:.2} \
         ({:.0} % recovered), true + refinement {true_refined:.2}; pose error {:.3}° / {:.4} → {:.3}° / {:.4} \
         (noise {NOISE_DEG}°, {shift:.4})",
        100.0 * recovered,
        before.0,
        before.1,
        after.0,
        after.1
    );
    assert!(truth - noisy > 2.0, "the noise should cost PSNR: {truth} vs {noisy}");
    assert!(recovered > 0.6, "refinement recovered {:.0} % of the PSNR the noise cost", 100.0 * recovered);
    assert!(after.0 < 0.5 * before.0, "rotation error {} → {}", before.0, after.0);
    assert!(after.1 < 0.8 * before.1, "centre error {} → {}", before.1, after.1);
    assert!(true_refined > truth - 0.3, "refinement on true poses cost {} dB", truth - true_refined);
    let summary = read_summary(&dir.join("refined"));
    assert!(summary.pose.is_some_and(|p| p.images == 100 && p.mean_rotation_deg > 0.5));
    let _ = std::fs::remove_dir_all(&dir);
}
