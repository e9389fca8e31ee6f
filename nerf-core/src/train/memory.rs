//! What a run will need in memory, estimated from its config before anything is allocated, so
//! that a size with no upper bound (`train.batch_size = 10¹²`, `model.nerf.width = 10⁵`, an
//! image of 10⁵ × 10⁵) is refused with the key that set it instead of aborting the process.
//!
//! The figures are estimates in f64 (they never overflow): the parameters with their gradient
//! and Adam's two moments (4 copies of f32), the activations one training step keeps for its
//! backward pass (every layer's input and output, in f32, plus as much again while the backward
//! runs), the images of the scene, and the per-sample tables of the ngp and MPI lookups. They
//! are meant to be within a small factor of the measured peak (docs/reliability.md compares
//! them), which is all a guard against sizes a thousand times too large needs.

use nerf_data::{DataKind, SceneSplit};

use crate::config::{EncodingKind, ModelKind, RunConfig};
use crate::encoding::{frequency_width, gaussian_width};
use crate::models::SceneModelConfig;

/// Bytes of one f32.
pub const F32: f64 = 4.0;
/// A parameter in training: its value, its gradient and Adam's two moments.
pub const PER_PARAMETER: f64 = 4.0 * F32;
/// An activation kept for the backward pass, and its gradient while the backward runs.
pub const PER_ACTIVATION: f64 = 2.0 * F32;

/// One part of an estimate.
#[derive(Debug, Clone, PartialEq)]
pub struct MemoryPart {
    /// What it holds.
    pub what: String,
    /// The config keys that set its size.
    pub keys: String,
    pub bytes: f64,
}

/// An estimate of a run's peak memory, by part.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct MemoryEstimate {
    pub parts: Vec<MemoryPart>,
}

impl MemoryEstimate {
    /// Adds a part: `what` it holds, the config `keys` that size it, its `bytes`.
    pub fn add(&mut self, what: impl Into<String>, keys: &str, bytes: f64) {
        self.parts.push(MemoryPart { what: what.into(), keys: keys.to_owned(), bytes });
    }

    /// The sum of the parts, in bytes.
    pub fn total(&self) -> f64 {
        self.parts.iter().map(|p| p.bytes).sum()
    }

    /// The largest part.
    pub fn largest(&self) -> Option<&MemoryPart> {
        self.parts.iter().max_by(|a, b| a.bytes.total_cmp(&b.bytes))
    }

    /// An error naming the largest part and its keys when the total exceeds `limit` bytes
    /// (`limit_source` says where the limit comes from).
    pub fn check(&self, limit: f64, limit_source: &str) -> Result<(), String> {
        let total = self.total();
        if total <= limit {
            return Ok(());
        }
        let largest = self.largest().map_or(String::new(), |p| {
            format!("; the largest part is {} ({}), set by {}", p.what, human_bytes(p.bytes), p.keys)
        });
        Err(format!(
            "this config needs about {} but {limit_source} allows {}{largest}: lower it (or raise the limit with \
             --max-memory)",
            human_bytes(total),
            human_bytes(limit)
        ))
    }
}

/// `bytes` as B, KiB, MiB, GiB or TiB (and beyond as TiB).
pub fn human_bytes(bytes: f64) -> String {
    let units = ["B", "KiB", "MiB", "GiB", "TiB"];
    let mut v = bytes;
    let mut u = 0;
    while v >= 1024.0 && u + 1 < units.len() {
        v /= 1024.0;
        u += 1;
    }
    if u == 0 { format!("{v:.0} {}", units[u]) } else { format!("{v:.1} {}", units[u]) }
}

/// Parameters of an MLP `input → [width] × depth → output` (weights and biases).
pub fn mlp_params(input: f64, width: f64, depth: f64, output: f64) -> f64 {
    if depth == 0.0 {
        return (input + 1.0) * output;
    }
    (input + 1.0) * width + (depth - 1.0) * (width + 1.0) * width + (width + 1.0) * output
}

/// The data a config loads, before it is loaded: the procedural scene's renders or the
/// embedded image, whose sizes come from the config alone. Files are bounded by their size on
/// disk and not estimated here.
pub fn data_memory(config: &RunConfig) -> MemoryEstimate {
    let d = &config.data;
    let side = d.image_size as f64;
    let mut m = MemoryEstimate::default();
    match d.kind {
        DataKind::Procedural => {
            let views = d.views as f64 + d.val_views as f64;
            m.add(
                "the procedural scene's images",
                "data.image_size, data.views, data.val_views",
                views * side * side * 3.0,
            );
        }
        DataKind::Image if d.path.is_empty() => {
            m.add("the embedded image", "data.image_size", side * side * 3.0 * F32);
        }
        _ => {}
    }
    m
}

/// A training run of `config` on the scene `train` (`None` for an image fit of
/// `pixels` pixels): the model and one step's activations.
pub fn training_memory(config: &RunConfig, train: Option<&SceneSplit>, pixels: usize) -> MemoryEstimate {
    let mut m = MemoryEstimate::default();
    let batch = config.train.batch_size as f64;
    match (config.model.kind, train) {
        (ModelKind::Mlp, _) | (_, None) => {
            let e = &config.model.encoding;
            let input = 2.0;
            let encoded = match e.kind {
                EncodingKind::None => input,
                EncodingKind::Frequency => frequency_width(2, e.num_frequencies, e.include_input) as f64,
                EncodingKind::Gaussian => {
                    m.add("the Gaussian features", "model.encoding.num_features", input * e.num_features as f64 * F32);
                    gaussian_width(2, e.num_features, e.include_input) as f64
                }
            };
            let (width, depth) = (config.model.width as f64, config.model.depth as f64);
            let params = mlp_params(encoded, width, depth, 3.0);
            m.add("the MLP's parameters", "model.width, model.depth", params * PER_PARAMETER);
            let rows = if batch == 0.0 { pixels as f64 } else { batch.min(pixels as f64) };
            let per_row = encoded + 2.0 * width * depth + 3.0;
            m.add(
                "one step's activations",
                "train.batch_size, model.width, model.depth",
                rows * per_row * PER_ACTIVATION,
            );
            m.add("the target and its coordinates", "data.image_size", pixels as f64 * 5.0 * F32 * 2.0);
        }
        (_, Some(train)) => SceneModelConfig::method_memory(config, train, &mut m),
    }
    if let Some(t) = train {
        m.add("the training images", "data.path, data.downscale", t.memory_bytes() as f64);
    }
    m
}

/// The memory this machine has available (Linux `MemAvailable`), in bytes, where known.
pub fn available_memory() -> Option<f64> {
    let text = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = text.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kib: f64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use burn::module::Module;
    use burn::prelude::Device;

    use crate::config::load_config_str;
    use crate::field::CoordinateFieldConfig;
    use crate::models::nerf::NerfModelConfig;

    fn part<'a>(m: &'a MemoryEstimate, what: &str) -> &'a MemoryPart {
        m.parts.iter().find(|p| p.what.contains(what)).unwrap_or_else(|| panic!("no part {what}: {m:?}"))
    }

    #[test]
    fn parameter_counts_are_the_models_own() {
        for sets in [vec![], vec!["model.width=17", "model.depth=1"], vec!["model.depth=0"]] {
            let sets: Vec<String> = sets.into_iter().map(String::from).collect();
            let c = load_config_str("", "t.toml", &sets).expect("image config").config;
            let model = CoordinateFieldConfig::from_run(&c, 2, 3).init(&Device::flex());
            let m = training_memory(&c, None, 64 * 64);
            assert_eq!(part(&m, "MLP's parameters").bytes, model.num_params() as f64 * PER_PARAMETER, "{sets:?}");
        }
        let scene = "[data]\nkind = \"procedural\"\nimage_size = 8\nviews = 2\nval_views = 1\n\
                     [model]\nkind = \"nerf\"\n[train]\nbatch_size = 64\n";
        for sets in [vec![], vec!["model.nerf.fine_samples=0", "model.nerf.skips=[0, 2]", "model.nerf.width=32"]] {
            let sets: Vec<String> = sets.into_iter().map(String::from).collect();
            let c = load_config_str(scene, "t.toml", &sets).expect("nerf config").config;
            let train = nerf_data::load_split(&c.data, nerf_data::Split::Train).expect("scene");
            let model = NerfModelConfig::from_run(&c).init(&Device::flex());
            let m = training_memory(&c, Some(&train), 0);
            assert_eq!(part(&m, "NeRF fields").bytes, model.num_params() as f64 * PER_PARAMETER, "{sets:?}");
        }
        let ngp = "[data]\nkind = \"procedural\"\nimage_size = 8\nviews = 3\nval_views = 1\n[model]\nkind = \"ngp\"\n\
                   [model.ngp]\nmax_log2_table = 12\n[train]\nbatch_size = 16\n";
        for sets in [
            vec![],
            vec!["model.ngp.density_depth=0", "model.ngp.color_depth=3", "model.ngp.geo_features=7"],
            vec!["model.nerfw.appearance_dim=3", "model.nerfw.transient_dim=2", "model.nerfw.transient_depth=3"],
        ] {
            let sets: Vec<String> = sets.into_iter().map(String::from).collect();
            let c = load_config_str(ngp, "t.toml", &sets).expect("ngp config").config;
            let train = nerf_data::load_split(&c.data, nerf_data::Split::Train).expect("scene");
            let model = SceneModelConfig::from_run(&c, &train).init(&Device::flex());
            let m = training_memory(&c, Some(&train), 0);
            let counted: f64 =
                ["hash table", "MLPs' parameters", "per-image latents"].iter().map(|p| part(&m, p).bytes).sum();
            assert_eq!(counted, model.num_params() as f64 * PER_PARAMETER, "{sets:?}");
        }
    }

    #[test]
    fn absurd_sizes_are_refused_naming_their_key() {
        let scene = "[data]\nkind = \"procedural\"\nimage_size = 8\nviews = 2\nval_views = 1\n\
                     [model]\nkind = \"nerf\"\n[train]\nbatch_size = 64\n";
        let c = load_config_str(scene, "t.toml", &["train.batch_size=1000000000000".into()]).expect("config").config;
        let train = nerf_data::load_split(&c.data, nerf_data::Split::Train).expect("scene");
        let e =
            training_memory(&c, Some(&train), 0).check(24.0 * 1024f64.powi(3), "this machine").expect_err("too big");
        assert!(e.contains("train.batch_size") && e.contains("TiB"), "{e}");
        let c = load_config_str(scene, "t.toml", &["data.image_size=100000".into()]).expect("config").config;
        let e = data_memory(&c).check(24.0 * 1024f64.powi(3), "this machine").expect_err("too big");
        assert!(e.contains("data.image_size"), "{e}");
        // Every size key of the ngp and MPI models counts, without allocating what it asks for.
        let ngp = "[data]\nkind = \"procedural\"\nimage_size = 8\nviews = 2\nval_views = 1\n[model]\nkind = \"ngp\"\n\
                   [train]\nbatch_size = 16\n";
        for (key, named) in [
            ("model.ngp.color_depth", "model.ngp.color_depth"),
            ("model.ngp.density_width", "model.ngp.density_width"),
            ("model.ngp.geo_features", "model.ngp.geo_features"),
            ("model.nerfw.appearance_dim", "model.nerfw.appearance_dim"),
            ("model.nerfw.transient_depth", "model.nerfw.transient_depth"),
        ] {
            let mut sets = vec![format!("{key}=1099511627776")];
            if key.starts_with("model.nerfw.transient") {
                sets.push("model.nerfw.transient_dim=2".into());
            }
            let c = load_config_str(ngp, "t.toml", &sets).expect("config").config;
            let train = nerf_data::load_split(&c.data, nerf_data::Split::Train).expect("scene");
            let e = training_memory(&c, Some(&train), 0).check(24.0 * 1024f64.powi(3), "this machine");
            assert!(e.expect_err("too big").contains(named), "{key}");
        }
        let mpi = "[data]\nkind = \"procedural\"\nimage_size = 8\nviews = 2\nval_views = 1\n[model]\nkind = \"mpi\"\n\
                   [train]\nbatch_size = 16\n";
        let c = load_config_str(mpi, "t.toml", &["model.mpi.planes=1099511627776".into()]).expect("config").config;
        let train = nerf_data::load_split(&c.data, nerf_data::Split::Train).expect("scene");
        let e = training_memory(&c, Some(&train), 0).check(24.0 * 1024f64.powi(3), "this machine");
        assert!(e.expect_err("too big").contains("model.mpi.planes"));
        // The presets fit in a few GiB.
        let c = load_config_str(scene, "t.toml", &[]).expect("config").config;
        assert!(training_memory(&c, Some(&train), 0).total() < 4.0 * 1024f64.powi(3));
    }

    #[test]
    fn sizes_read_well() {
        assert_eq!(human_bytes(512.0), "512 B");
        assert_eq!(human_bytes(1536.0), "1.5 KiB");
        assert_eq!(human_bytes(3.0 * 1024f64.powi(4)), "3.0 TiB");
        assert_eq!(human_bytes(5.0 * 1024f64.powi(5)), "5120.0 TiB");
    }
}
