//! Semantic checks of a resolved config: values that parse but cannot run.

use nerf_data::{Background, DataKind};

use crate::config::encoding::EncodingKind;
use crate::config::error::ConfigError;
use crate::config::eval::EvalAppearance;
use crate::config::model::ModelKind;
use crate::config::run::RunConfig;
use crate::models::SceneModelConfig;

/// The range checks every section's validation shares; each error names the key and where
/// its value was set (file and line, or the `--set` that set it).
pub struct Checks<'a> {
    origin: &'a dyn Fn(&str) -> String,
}

impl Checks<'_> {
    /// An error on `key`.
    pub fn bad(&self, key: &str, message: String) -> ConfigError {
        ConfigError::Invalid { origin: (self.origin)(key), key: key.to_owned(), message }
    }

    /// `v` must be finite and above 0.
    pub fn positive(&self, key: &str, v: f64) -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 { Ok(()) } else { Err(self.bad(key, format!("{v} must be a finite number > 0"))) }
    }

    /// `v` must be at least `min`.
    pub fn at_least(&self, key: &str, v: usize, min: usize) -> Result<(), ConfigError> {
        if v >= min { Ok(()) } else { Err(self.bad(key, format!("{v} must be at least {min}"))) }
    }
}

/// Checks ranges; `origin(key)` names where the offending value was set.
pub(crate) fn validate(c: &RunConfig, origin: &dyn Fn(&str) -> String) -> Result<(), ConfigError> {
    let checks = Checks { origin };
    let bad = |key: &str, message: String| checks.bad(key, message);
    let positive = |key: &str, v: f64| checks.positive(key, v);
    let at_least = |key: &str, v: usize, min: usize| checks.at_least(key, v, min);
    positive("train.lr", c.train.lr)?;
    positive("train.lr_final_ratio", c.train.lr_final_ratio)?;
    pairing(c, &bad)?;
    at_least("train.steps", c.train.steps, 1)?;
    at_least("train.log_every", c.train.log_every, 1)?;
    if !(c.train.max_seconds.is_finite() && c.train.max_seconds >= 0.0) {
        return Err(bad(
            "train.max_seconds",
            format!("{} must be a finite number ≥ 0 (0 = no limit)", c.train.max_seconds),
        ));
    }
    if !(c.train.lr_decay_seconds.is_finite() && c.train.lr_decay_seconds >= 0.0) {
        return Err(bad(
            "train.lr_decay_seconds",
            format!("{} must be a finite number ≥ 0 (0 = decay by steps)", c.train.lr_decay_seconds),
        ));
    }
    if c.train.lr_decay_seconds > 0.0 && !c.model.kind.is_scene() {
        return Err(bad(
            "train.lr_decay_seconds",
            format!("the clock schedule is a scene fit's (nerf, ngp, mpi); model.kind is \"{}\"", c.model.kind),
        ));
    }
    at_least("model.width", c.model.width, 1)?;
    if !c.eval.at_seconds.windows(2).all(|w| w[0] <= w[1])
        || !c.eval.at_seconds.iter().all(|v| v.is_finite() && *v >= 0.0)
    {
        return Err(bad("eval.at_seconds", format!("{:?} must be finite, ≥ 0 and ascending", c.eval.at_seconds)));
    }
    at_least("data.image_size", c.data.image_size, 2)?;
    at_least("data.downscale", c.data.downscale, 1)?;
    at_least("data.holdout_every", c.data.holdout_every, 2)?;
    if c.data.holdout_outer > 0 && c.data.kind != DataKind::Llff {
        return Err(bad(
            "data.holdout_outer",
            format!("the outer-camera split is for LLFF scenes (data.kind is \"{}\")", c.data.kind),
        ));
    }
    if c.data.sky && c.data.kind != DataKind::Procedural {
        return Err(bad(
            "data.sky",
            format!("the sky surrounds the procedural scene (data.kind is \"{}\")", c.data.kind),
        ));
    }
    at_least("data.views", c.data.views, 1)?;
    at_least("data.val_views", c.data.val_views, 1)?;
    if let Background::Color(rgb) = c.data.background
        && !rgb.iter().all(|v| (0.0..=1.0).contains(v))
    {
        return Err(bad("data.background", format!("colour {rgb:?} must lie in [0, 1]")));
    }
    SceneModelConfig::validate_method(c, &checks)?;
    let noise = &c.data.pose_noise;
    if !(noise.rotation_deg.is_finite() && (0.0..=180.0).contains(&noise.rotation_deg)) {
        return Err(bad("data.pose_noise.rotation_deg", format!("{} must lie in [0, 180]", noise.rotation_deg)));
    }
    if !(noise.translation.is_finite() && noise.translation >= 0.0) {
        return Err(bad("data.pose_noise.translation", format!("{} must be a length ≥ 0", noise.translation)));
    }
    if c.train.pose.enabled && c.model.kind != ModelKind::Ngp {
        return Err(bad(
            "train.pose.enabled",
            format!("pose refinement is built on the ngp model; set model.kind = \"ngp\" (it is \"{}\")", c.model.kind),
        ));
    }
    let w = &c.model.nerfw;
    if (w.appearance_dim > 0 || w.transient_dim > 0) && c.model.kind != ModelKind::Ngp {
        let key = if w.appearance_dim > 0 { "model.nerfw.appearance_dim" } else { "model.nerfw.transient_dim" };
        return Err(bad(
            key,
            format!("NeRF-W latents are built on the ngp model; set model.kind = \"ngp\" (it is \"{}\")", c.model.kind),
        ));
    }
    if w.transient_dim > 0 {
        at_least("model.nerfw.transient_width", w.transient_width, 1)?;
        at_least("model.nerfw.transient_depth", w.transient_depth, 1)?;
        positive("model.nerfw.beta_min", f64::from(w.beta_min))?;
        if !(w.transient_density_weight.is_finite() && w.transient_density_weight >= 0.0) {
            return Err(bad(
                "model.nerfw.transient_density_weight",
                format!("{} must be finite and ≥ 0", w.transient_density_weight),
            ));
        }
    }
    let d = &c.data.wild;
    if d.enabled {
        if !(0.0..=1.0).contains(&d.occluded_fraction) {
            return Err(bad("data.wild.occluded_fraction", format!("{} must lie in [0, 1]", d.occluded_fraction)));
        }
        at_least("data.wild.max_occluders", d.max_occluders, 1)?;
        let [lo, hi] = d.occluder_size;
        if !(lo > 0.0 && lo <= hi && hi <= 1.0) {
            return Err(bad(
                "data.wild.occluder_size",
                format!("{:?} must be [min, max] with 0 < min ≤ max ≤ 1", d.occluder_size),
            ));
        }
        for (key, v) in [
            ("data.wild.exposure_stops", d.exposure_stops),
            ("data.wild.white_balance", d.white_balance),
            ("data.wild.tone", d.tone),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, format!("{v} must be finite and ≥ 0")));
            }
        }
    }
    if c.eval.appearance == EvalAppearance::LeftHalf {
        at_least("eval.appearance_rays", c.eval.appearance_rays, 1)?;
        positive("eval.appearance_lr", c.eval.appearance_lr)?;
    }
    if c.model.kind.is_scene() {
        if c.train.batch_size == 0 {
            // 0 (the default) means "every pixel" for an image fit; a scene has no such size.
            return Err(bad(
                "train.batch_size",
                format!(
                    "0 means every pixel of the image, which only an image fit has: a {} model needs rays per \
                     step (the presets use 1024 to 4096)",
                    c.model.kind
                ),
            ));
        }
        at_least("eval.chunk", c.eval.chunk, 1)?;
        if !(c.train.precrop_fraction > 0.0 && c.train.precrop_fraction <= 1.0) {
            return Err(bad("train.precrop_fraction", format!("{} must lie in (0, 1]", c.train.precrop_fraction)));
        }
    }
    match c.model.encoding.kind {
        EncodingKind::Frequency => at_least("model.encoding.num_frequencies", c.model.encoding.num_frequencies, 1)?,
        EncodingKind::Gaussian => {
            at_least("model.encoding.num_features", c.model.encoding.num_features, 1)?;
            positive("model.encoding.scale", c.model.encoding.scale)?;
        }
        EncodingKind::None => {}
    }
    Ok(())
}

/// The data and the model must suit each other: a coordinate MLP fits a 2D image, the scene
/// models fit posed scenes.
fn pairing(c: &RunConfig, bad: &dyn Fn(&str, String) -> ConfigError) -> Result<(), ConfigError> {
    match (c.data.kind, c.model.kind) {
        (DataKind::Image, ModelKind::Mlp) => Ok(()),
        (DataKind::Image, kind) => {
            Err(bad("model.kind", format!("model.kind = \"{kind}\" needs a posed scene, but data.kind = \"image\"")))
        }
        (kind, ModelKind::Mlp) => Err(bad(
            "model.kind",
            format!(
                "data.kind = \"{kind}\" is a posed scene: set model.kind = \"nerf\", \"ngp\" or \"mpi\" (it is \"mlp\")"
            ),
        )),
        (_, ModelKind::Nerf | ModelKind::Ngp | ModelKind::Mpi) => Ok(()),
    }
}
