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
use crate::models::SceneModelConfig;

/// Bytes of one f32.
const F32: f64 = 4.0;
/// A parameter in training: its value, its gradient and Adam's two moments.
const PER_PARAMETER: f64 = 4.0 * F32;
/// An activation kept for the backward pass, and its gradient while the backward runs.
const PER_ACTIVATION: f64 = 2.0 * F32;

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
    fn add(&mut self, what: impl Into<String>, keys: &str, bytes: f64) {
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
fn mlp_params(input: f64, width: f64, depth: f64, output: f64) -> f64 {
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
                EncodingKind::Frequency => {
                    input * (if e.include_input { 1.0 } else { 0.0 } + 2.0 * e.num_frequencies as f64)
                }
                EncodingKind::Gaussian => {
                    m.add("the Gaussian features", "model.encoding.num_features", input * e.num_features as f64 * F32);
                    2.0 * e.num_features as f64 + if e.include_input { input } else { 0.0 }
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
        (ModelKind::Nerf, Some(_)) => {
            let n = &config.model.nerf;
            let pe = 3.0 + 6.0 * n.position_frequencies as f64;
            let de = 3.0 + 6.0 * n.direction_frequencies as f64;
            let (w, depth, cw) = (n.width as f64, n.depth as f64, n.color_width as f64);
            // Layer i + 1 (and the heads after the last layer) also read γ(x) after a skip at i.
            let last = n.depth.saturating_sub(1);
            let inner_skips = n.skips.iter().filter(|s| **s < last).count() as f64;
            let head_input = if n.skips.contains(&last) { w + pe } else { w };
            let trunk = (pe + 1.0) * w + (depth - 1.0).max(0.0) * (w + 1.0) * w + inner_skips * pe * w;
            let heads = (head_input + 1.0) * (1.0 + w) + mlp_params(w + de, cw, 1.0, 3.0);
            let fields = if n.fine_samples > 0 { 2.0 } else { 1.0 };
            let keys = "model.nerf.width, model.nerf.depth, model.nerf.color_width";
            m.add("the NeRF fields' parameters", keys, fields * (trunk + heads) * PER_PARAMETER);
            let (coarse, fine) = (n.coarse_samples as f64, n.fine_samples as f64);
            let samples = if n.fine_samples > 0 { 2.0 * coarse + fine } else { coarse };
            let per_sample = pe + de + 2.0 * w * (depth + 2.0) + 2.0 * cw + 16.0;
            m.add(
                "one step's activations",
                "train.batch_size, model.nerf.coarse_samples, model.nerf.fine_samples, model.nerf.width, \
                 model.nerf.depth",
                batch * samples * per_sample * PER_ACTIVATION,
            );
        }
        (ModelKind::Ngp, Some(train)) => {
            let SceneModelConfig::Ngp(c) = SceneModelConfig::from_run(config, train) else { unreachable!() };
            let n = &config.model.ngp;
            let f = c.field.hash.features as f64;
            let levels = c.field.hash.levels as f64;
            let table = c.field.hash.table_rows() as f64 * f;
            m.add(
                "the hash table",
                "model.ngp.levels, model.ngp.log2_table, model.ngp.features_per_level",
                table * PER_PARAMETER,
            );
            let grid = (c.grid_resolution as f64).powi(3);
            m.add("the occupancy grid", "model.ngp.grid_resolution", grid * 5.0);
            // The MLPs (ngp/field.rs): density `L·F → [density_width] × density_depth → 1 + geo`,
            // colour `1 + geo + 16 (SH) + appearance_dim → [color_width] × color_depth → 3`, and
            // NeRF-W's latents and transient head `L·F + transient_dim → … → 5`.
            let fc = &c.field;
            let w = &fc.nerfw;
            let geo = fc.geo_features as f64;
            let (dw, dd) = (fc.density_width as f64, fc.density_depth as f64);
            let (cw, cd) = (fc.color_width as f64, fc.color_depth as f64);
            let (images, adim, tdim) = (w.images as f64, w.appearance_dim as f64, w.transient_dim as f64);
            let (tw, td) = (w.transient_width.max(1) as f64, w.transient_depth as f64);
            let mut mlps = mlp_params(levels * f, dw, dd, 1.0 + geo) + mlp_params(1.0 + geo + 16.0 + adim, cw, cd, 3.0);
            if w.transient_dim > 0 {
                mlps += mlp_params(levels * f + tdim, tw, td, 5.0);
            }
            const MLP_KEYS: &str = "model.ngp.density_width, model.ngp.density_depth, model.ngp.geo_features, \
                                    model.ngp.color_width, model.ngp.color_depth, model.nerfw.appearance_dim, \
                                    model.nerfw.transient_dim, model.nerfw.transient_width, \
                                    model.nerfw.transient_depth";
            m.add("the MLPs' parameters", MLP_KEYS, mlps * PER_PARAMETER);
            m.add(
                "the per-image latents",
                "model.nerfw.appearance_dim, model.nerfw.transient_dim",
                images * (adim + tdim) * PER_PARAMETER,
            );
            let samples = if n.sample_budget > 0 {
                n.sample_budget as f64 + n.max_samples as f64
            } else {
                batch * n.max_samples as f64
            };
            // Per sample: 8 corners per level (row index, weight and the features read), every
            // MLP layer's input and output, the spherical harmonics and the packed layout.
            let mut layers = levels * f + dw * dd + 1.0 + geo + (1.0 + geo + 16.0 + adim) + cw * cd + 3.0;
            if w.transient_dim > 0 {
                layers += levels * f + tdim + tw * td + 5.0;
            }
            let per_sample = levels * 8.0 * (2.0 + f) + 2.0 * layers + 64.0;
            m.add(
                "one step's samples",
                &format!(
                    "model.ngp.sample_budget (or train.batch_size × model.ngp.max_samples), model.ngp.levels, \
                     {MLP_KEYS}"
                ),
                samples * per_sample * PER_ACTIVATION,
            );
        }
        (ModelKind::Mpi, Some(train)) => {
            // The plane sizes from a two-plane copy: the model's own geometry holds one depth per
            // plane, which an absurd `model.mpi.planes` must not allocate just to be refused.
            let mut two = config.clone();
            two.model.mpi.planes = 2;
            let SceneModelConfig::Mpi(c) = SceneModelConfig::from_run(&two, train) else { unreachable!() };
            let planes = config.model.mpi.planes as f64;
            let texels = planes * c.geometry.width as f64 * c.geometry.height as f64;
            m.add("the planes", "model.mpi.planes, model.mpi.width, model.mpi.height", texels * 4.0 * PER_PARAMETER);
            let reads = batch * planes * 4.0 * 4.0;
            m.add("one step's plane reads", "train.batch_size, model.mpi.planes", reads * 3.0 * PER_ACTIVATION);
        }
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
