//! Semantic checks of a resolved config: values that parse but cannot run.

use nerf_data::{Background, DataKind};

use crate::config::auto::Auto;
use crate::config::encoding::EncodingKind;
use crate::config::error::ConfigError;
use crate::config::eval::EvalAppearance;
use crate::config::model::ModelKind;
use crate::config::ngp::{Contraction, Marcher};
use crate::config::run::RunConfig;
use crate::kernels::Kernels;

/// The finest hash grid a config may ask for (cells per axis); the vertex coordinates are
/// 32-bit, and instant-ngp's largest scenes use a few thousand.
pub const MAX_HASH_RESOLUTION: usize = 1 << 16;

/// Checks ranges; `origin(key)` names where the offending value was set.
pub(crate) fn validate(c: &RunConfig, origin: &dyn Fn(&str) -> String) -> Result<(), ConfigError> {
    let bad = |key: &str, message: String| ConfigError::Invalid { origin: origin(key), key: key.to_owned(), message };
    let positive = |key: &str, v: f64| -> Result<(), ConfigError> {
        if v.is_finite() && v > 0.0 { Ok(()) } else { Err(bad(key, format!("{v} must be a finite number > 0"))) }
    };
    let at_least = |key: &str, v: usize, min: usize| -> Result<(), ConfigError> {
        if v >= min { Ok(()) } else { Err(bad(key, format!("{v} must be at least {min}"))) }
    };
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
    if c.model.kind == ModelKind::Nerf {
        let n = &c.model.nerf;
        at_least("model.nerf.width", n.width, 1)?;
        at_least("model.nerf.depth", n.depth, 1)?;
        at_least("model.nerf.color_width", n.color_width, 1)?;
        at_least("model.nerf.coarse_samples", n.coarse_samples, if n.fine_samples > 0 { 3 } else { 2 })?;
        if let Some(s) = n.skips.iter().find(|s| **s >= n.depth) {
            return Err(bad("model.nerf.skips", format!("layer {s} does not exist (depth {})", n.depth)));
        }
        if !(n.raw_noise_std.is_finite() && n.raw_noise_std >= 0.0) {
            return Err(bad("model.nerf.raw_noise_std", format!("{} must be finite and ≥ 0", n.raw_noise_std)));
        }
    }
    if c.model.kind == ModelKind::Ngp {
        let n = &c.model.ngp;
        let auto_at_least = |key: &str, v: Auto<usize>, min: usize| match v {
            Auto::Value(v) => at_least(key, v, min),
            Auto::Auto => Ok(()),
        };
        auto_at_least("model.ngp.levels", n.levels, 1)?;
        if let Auto::Value(l) = n.levels
            && l > 32
        {
            return Err(bad("model.ngp.levels", format!("{l} must be at most 32")));
        }
        for (key, v) in
            [("model.ngp.log2_table", n.log2_table), ("model.ngp.max_log2_table", Auto::Value(n.max_log2_table))]
        {
            if let Auto::Value(t) = v
                && !(10..=24).contains(&t)
            {
                return Err(bad(key, format!("{t} must lie in 10..=24")));
            }
        }
        at_least("model.ngp.features_per_level", n.features_per_level, 1)?;
        at_least("model.ngp.base_resolution", n.base_resolution, 1)?;
        auto_at_least("model.ngp.finest_resolution", n.finest_resolution, n.base_resolution)?;
        for (key, v) in [
            ("model.ngp.base_resolution", Auto::Value(n.base_resolution)),
            ("model.ngp.finest_resolution", n.finest_resolution),
        ] {
            if let Auto::Value(r) = v
                && r > MAX_HASH_RESOLUTION
            {
                return Err(bad(key, format!("{r} must be at most {MAX_HASH_RESOLUTION} cells per axis")));
            }
        }
        auto_at_least("model.ngp.grid_resolution", n.grid_resolution, 1)?;
        if let Auto::Value(g) = n.grid_resolution
            && g > 512
        {
            return Err(bad("model.ngp.grid_resolution", format!("{g} must be at most 512")));
        }
        for (key, v) in [
            ("model.ngp.density_width", n.density_width),
            ("model.ngp.color_width", n.color_width),
            ("model.ngp.grid_update_every", n.grid_update_every),
            ("model.ngp.max_samples", n.max_samples),
        ] {
            at_least(key, v, 1)?;
        }
        if !(n.aabb.is_empty()
            || (n.aabb.len() == 6
                && (0..3).all(|a| n.aabb[a].is_finite() && n.aabb[a + 3].is_finite() && n.aabb[a] < n.aabb[a + 3])))
        {
            return Err(bad(
                "model.ngp.aabb",
                format!("{:?} must be [] or [xmin, ymin, zmin, xmax, ymax, zmax] with min < max", n.aabb),
            ));
        }
        positive("model.ngp.grid_threshold", f64::from(n.grid_threshold))?;
        if !(n.grid_decay > 0.0 && n.grid_decay <= 1.0) {
            return Err(bad("model.ngp.grid_decay", format!("{} must lie in (0, 1]", n.grid_decay)));
        }
        if !(0.0..=1.0).contains(&n.grid_fraction) {
            return Err(bad("model.ngp.grid_fraction", format!("{} must lie in [0, 1]", n.grid_fraction)));
        }
        if let Auto::Value(step) = n.step {
            positive("model.ngp.step", f64::from(step))?;
        }
        if !(0.0..1.0).contains(&n.early_stop) {
            return Err(bad("model.ngp.early_stop", format!("{} must lie in [0, 1)", n.early_stop)));
        }
        if n.contraction == Contraction::Mipnerf360 && c.data.kind == DataKind::Llff && c.data.ndc {
            return Err(bad(
                "model.ngp.contraction",
                "\"mipnerf360\" contracts world space, and LLFF with data.ndc = true is already bounded \
                 (NDC): set data.ndc = false"
                    .to_owned(),
            ));
        }
        if n.marcher == Marcher::Device {
            let why = if n.kernels == Kernels::Tensor {
                Some("the tensor kernels look the hash rows up from host positions: set model.ngp.kernels = \"fused\"")
            } else if n.contraction != Contraction::None {
                Some("an unbounded (contracted) scene marches on the host: set model.ngp.contraction = \"none\"")
            } else if c.model.nerfw.transient_dim > 0 {
                Some("the transient field's composite reads the samples on the host: set model.nerfw.transient_dim = 0")
            } else {
                None
            };
            if let Some(why) = why {
                return Err(bad(
                    "model.ngp.marcher",
                    format!("\"device\" cannot run here: {why} (or marcher = \"auto\")"),
                ));
            }
        }
    }
    if c.model.kind == ModelKind::Mpi {
        let m = &c.model.mpi;
        at_least("model.mpi.planes", m.planes, 2)?;
        for (key, v) in [("model.mpi.width", m.width), ("model.mpi.height", m.height)] {
            if let Auto::Value(v) = v {
                at_least(key, v, 2)?;
            }
        }
        if !(m.padding.is_finite() && (0.0..=2.0).contains(&m.padding)) {
            return Err(bad("model.mpi.padding", format!("{} must lie in [0, 2]", m.padding)));
        }
        if let Auto::Value(near) = m.near {
            positive("model.mpi.near", f64::from(near))?;
        }
        if let Auto::Value(far) = m.far {
            if !(far > 0.0) {
                return Err(bad("model.mpi.far", format!("{far} must be > 0")));
            }
            if let Auto::Value(near) = m.near
                && !(far > near)
            {
                return Err(bad("model.mpi.far", format!("{far} must be beyond model.mpi.near ({near})")));
            }
        }
        at_least("model.mpi.net_width", m.net_width, 1)?;
        at_least("model.mpi.net_neighbours", m.net_neighbours, 2)?;
        if !(m.tv_weight.is_finite() && m.tv_weight >= 0.0) {
            return Err(bad("model.mpi.tv_weight", format!("{} must be finite and ≥ 0", m.tv_weight)));
        }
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
