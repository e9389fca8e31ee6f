//! `[data.pose_noise]`: seeded errors added to the training cameras' poses, to measure pose
//! refinement against poses known to be right (BARF's synthetic perturbation of the
//! NeRF-synthetic scenes). Each training camera is rotated about its own centre by exactly
//! `rotation_deg` about a uniformly random axis, and its centre moved by exactly
//! `translation` scene units in a uniformly random direction, both drawn from `seed` and the
//! frame's index. Val and test keep their poses: they are what a fit is scored against.

use serde::{Deserialize, Serialize};

use crate::alignment::{axis_angle, mat_mul};
use crate::rng::Rng;
use crate::scene::SceneSplit;

/// `[data.pose_noise]` (all zero: no noise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct PoseNoise {
    pub rotation_deg: f64,
    /// Scene units (the loaded scene's, after any normalisation).
    pub translation: f64,
    pub seed: u64,
}

impl PoseNoise {
    /// Whether it changes anything.
    pub fn is_active(&self) -> bool {
        self.rotation_deg != 0.0 || self.translation != 0.0
    }
}

fn unit(rng: &mut Rng) -> [f64; 3] {
    loop {
        let v: [f64; 3] = std::array::from_fn(|_| rng.uniform_in(-1.0, 1.0));
        let n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
        if n > 1e-3 && n <= 1.0 {
            return v.map(|x| x / n);
        }
    }
}

/// Applies `noise` to every camera of `split` (see the module doc).
pub fn perturb_poses(split: &mut SceneSplit, noise: &PoseNoise) {
    for (i, frame) in split.frames.iter_mut().enumerate() {
        let mut rng = Rng::new(noise.seed, 0x706f_7365 ^ i as u64); // stream "pose"
        let r = axis_angle(unit(&mut rng), noise.rotation_deg.to_radians());
        let shift = unit(&mut rng).map(|v| v * noise.translation);
        let m = frame.camera.c2w;
        let rotated = mat_mul(r, [0, 1, 2].map(|i| [0, 1, 2].map(|j| f64::from(m[i][j]))));
        frame.camera.c2w = std::array::from_fn(|i| {
            [rotated[i][0] as f32, rotated[i][1] as f32, rotated[i][2] as f32, (f64::from(m[i][3]) + shift[i]) as f32]
        });
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::procedural::scene::ProceduralScene;
    use crate::scene::Split;

    #[test]
    fn each_camera_moves_by_exactly_the_stated_amounts() {
        let clean = ProceduralScene::default().split(Split::Train, 4, 8, [1.0; 3]);
        let mut noisy = clean.clone();
        let noise = PoseNoise { rotation_deg: 2.0, translation: 0.05, seed: 3 };
        perturb_poses(&mut noisy, &noise);
        for (a, b) in clean.frames.iter().zip(&noisy.frames) {
            let (ra, rb) = (a.camera.c2w, b.camera.c2w);
            // trace(Rb·Raᵀ) = 1 + 2 cos θ.
            let tr: f64 = (0..3).map(|i| (0..3).map(|k| f64::from(rb[i][k]) * f64::from(ra[i][k])).sum::<f64>()).sum();
            let angle = ((tr - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees();
            assert!((angle - 2.0).abs() < 1e-3, "{angle}");
            let d: f64 = (0..3).map(|i| (f64::from(rb[i][3]) - f64::from(ra[i][3])).powi(2)).sum::<f64>().sqrt();
            assert!((d - 0.05).abs() < 1e-6, "{d}");
        }
        let mut again = clean.clone();
        perturb_poses(&mut again, &noise);
        assert_eq!(again.frames[2].camera.c2w, noisy.frames[2].camera.c2w, "seeded");
    }
}
