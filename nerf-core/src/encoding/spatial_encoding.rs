//! The 3-D position encodings a scene field holds: one enum, one place.
//!
//! A field that encodes world (or contracted) positions `x ∈ box` holds a [`SpatialEncoding`]
//! and sees only what every encoding offers: its output width, its parameters, its kernels,
//! points prepared for it ([`SpatialPoints`]) and their features. Two encodings today:
//! - **hash**, the multiresolution hash grid of instant-ngp ([`HashEncoding`]);
//! - **frequency**, NeRF's positional encoding γ of the box-normalised position
//!   `u = 2 (x − min)/(max − min) − 1 ∈ [−1, 1]³` ([`BoxFrequencyEncoding`]): the same field
//!   and sampler with the lecture's encoding, the ablation of what the hash grid buys.
//!
//! Adding an encoding is a variant here (config, module, the match arms below) and its config
//! key in `[model.ngp]` (docs/architecture.md, "Add an encoding").
//!
//! Checkpoint compatibility: a field's record names its parameters by path, and a derived
//! enum module adds the variant's name to every path (`position_encoding.Hash.table`). This
//! enum's [`Module`] is written out so that it adds nothing (`position_encoding.table`, as
//! when the field held a hash grid directly), and its config serialises flattened into the
//! field's (`"hash": {…}`, the key checkpoints have always stored): weights and shapes written
//! before the encoding became a choice load unchanged (pinned by the tests below).

use burn::module::{Content, Devices, ModuleDisplay, ModuleDisplayDefault, ModuleMapper, ModuleVisitor};
use burn::prelude::*;
use serde::{Deserialize, Serialize};

use super::{
    FrequencyEncoding, FrequencyEncodingConfig, HashEncoding, HashEncodingConfig, HashLookup, frequency_width,
};
use crate::kernels::Kernels;

/// The configuration of a [`SpatialEncoding`]: which encoding, and its own settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SpatialEncodingConfig {
    Hash(HashEncodingConfig),
    Frequency(BoxFrequencyConfig),
}

/// γ with `frequencies` octaves of the position normalised to `[−1, 1]³` by the box.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BoxFrequencyConfig {
    /// Octaves `L` (NeRF: 10 for positions).
    pub frequencies: usize,
    pub aabb_min: [f32; 3],
    pub aabb_max: [f32; 3],
    /// The fused op or the tensor-op path (`model.kernels`).
    pub kernels: Kernels,
}

impl SpatialEncodingConfig {
    /// Builds the encoding; `seed` draws its parameters (the hash table).
    pub fn init(&self, seed: u64, device: &Device) -> SpatialEncoding {
        match self {
            Self::Hash(c) => SpatialEncoding::Hash(c.clone().with_seed(seed).init(device)),
            Self::Frequency(c) => SpatialEncoding::Frequency(BoxFrequencyEncoding {
                encoding: FrequencyEncodingConfig::new(3, c.frequencies).with_kernels(c.kernels).init(device),
                kernels: c.kernels,
                aabb_min: c.aabb_min.to_vec(),
                aabb_max: c.aabb_max.to_vec(),
                device: device.clone(),
            }),
        }
    }

    /// The width of the features of one point (without building the encoding).
    pub fn output_dim(&self) -> usize {
        match self {
            Self::Hash(c) => c.levels * c.features,
            Self::Frequency(c) => frequency_width(3, c.frequencies, true),
        }
    }

    /// Trainable parameters of the encoding it builds (without building it).
    pub fn num_params(&self) -> usize {
        match self {
            Self::Hash(c) => c.table_rows() * c.features,
            Self::Frequency(_) => 0,
        }
    }

    /// `f32` values a forward pass keeps per point for the encoding itself (the memory
    /// estimate's): the hash grid's 8 corners per level (row index, weight and the `F`
    /// features read); γ's scaled inputs and their sines and cosines.
    pub fn per_point_activations(&self) -> f64 {
        match self {
            Self::Hash(c) => c.levels as f64 * 8.0 * (2.0 + c.features as f64),
            Self::Frequency(_) => 2.0 * self.output_dim() as f64,
        }
    }

    /// `model.kernels` as the encoding carries it (the field's MLPs run the same choice).
    pub fn kernels(&self) -> Kernels {
        match self {
            Self::Hash(c) => c.kernels,
            Self::Frequency(c) => c.kernels,
        }
    }

    /// The config key's value that selects it (`model.ngp.encoding`).
    pub fn name(&self) -> &'static str {
        match self {
            Self::Hash(_) => "hash",
            Self::Frequency(_) => "frequency",
        }
    }

    /// The hash grid's settings, when it is one.
    pub fn hash(&self) -> Option<&HashEncodingConfig> {
        match self {
            Self::Hash(c) => Some(c),
            Self::Frequency(_) => None,
        }
    }

    /// One line for the fit's opening report.
    pub fn describe(&self) -> String {
        match self {
            Self::Hash(h) => format!(
                "hash {} levels × {} features, 2^{} rows max ({} rows), resolution {}..{}",
                h.levels,
                h.features,
                h.log2_table,
                h.table_rows(),
                h.base_resolution,
                h.finest_resolution
            ),
            Self::Frequency(c) => {
                format!("frequency γ, {} octaves ({} features, no parameters)", c.frequencies, self.output_dim())
            }
        }
    }
}

/// The frequency encoding of box-normalised positions (see the module doc).
#[derive(Module, Debug)]
pub struct BoxFrequencyEncoding {
    encoding: FrequencyEncoding,
    #[module(skip)]
    kernels: Kernels,
    aabb_min: Vec<f32>,
    aabb_max: Vec<f32>,
    /// Where its (parameter-free) outputs live.
    #[module(skip)]
    device: Device,
}

impl BoxFrequencyEncoding {
    /// # Shapes
    /// - `positions`: `[n, 3]` → `[n, 3 + 6L]`
    fn forward(&self, positions: Tensor<2>) -> Tensor<2> {
        let device = positions.device();
        let min = Tensor::<2>::from_data(TensorData::new(self.aabb_min.clone(), [1, 3]), &device);
        let max = Tensor::<2>::from_data(TensorData::new(self.aabb_max.clone(), [1, 3]), &device);
        let u = (positions - min.clone()) / (max - min) * 2.0 - 1.0;
        self.encoding.forward(u)
    }
}

/// A 3-D position encoding of any kind (see the module doc).
#[derive(Debug, Clone)]
pub enum SpatialEncoding {
    Hash(HashEncoding),
    Frequency(BoxFrequencyEncoding),
}

/// Points ready for [`SpatialEncoding::forward_points`]: looked up on the host (the hash
/// grid's tensor kernels) or positions on the encoding's device.
#[derive(Debug, Clone)]
pub enum SpatialPoints {
    Lookup(HashLookup),
    /// `positions`: `[count, 3]` on the encoding's device.
    Positions {
        count: usize,
        positions: Box<Tensor<2>>,
    },
}

impl SpatialPoints {
    /// Points held.
    pub fn len(&self) -> usize {
        match self {
            Self::Lookup(l) => l.points,
            Self::Positions { count, .. } => *count,
        }
    }

    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

impl SpatialEncoding {
    /// Output width of one point's features.
    pub fn output_dim(&self) -> usize {
        match self {
            Self::Hash(e) => e.output_dim(),
            Self::Frequency(e) => e.encoding.output_dim(),
        }
    }

    /// Which implementation runs.
    pub fn kernels(&self) -> Kernels {
        match self {
            Self::Hash(e) => e.kernels(),
            Self::Frequency(e) => e.kernels,
        }
    }

    /// The device its features are made on.
    pub fn device(&self) -> Device {
        match self {
            Self::Hash(e) => e.table.device(),
            Self::Frequency(e) => e.device.clone(),
        }
    }

    /// The hash grid, when it is one (its table, its lookups, its usage).
    pub fn hash(&self) -> Option<&HashEncoding> {
        match self {
            Self::Hash(e) => Some(e),
            Self::Frequency(_) => None,
        }
    }

    /// Features per point of the widest per-sample tensor a forward pass makes (the hash
    /// grid's tensor path gathers 8 corner rows per level).
    pub fn widest_features(&self) -> usize {
        match self {
            Self::Hash(e) if e.kernels() == Kernels::Tensor => 8 * e.output_dim(),
            _ => self.output_dim(),
        }
    }

    /// Readies `points` `[n · 3]` for [`forward_points`](Self::forward_points).
    pub fn prepare(&self, points: &[f32]) -> SpatialPoints {
        match self {
            Self::Hash(e) => e.prepare(points),
            Self::Frequency(_) => positions(points, &self.device()),
        }
    }

    /// Encodes prepared points.
    ///
    /// # Shapes
    /// - returns `[points.len(), output_dim]`
    ///
    /// # Panics
    /// On points looked up for a hash grid given to another encoding (points are prepared
    /// by the encoding that reads them).
    pub fn forward_points(&self, points: &SpatialPoints) -> Tensor<2> {
        match (self, points) {
            (Self::Hash(e), _) => e.forward_points(points),
            (Self::Frequency(_), SpatialPoints::Positions { count: 0, .. }) => {
                Tensor::zeros([0, self.output_dim()], &self.device())
            }
            (Self::Frequency(e), SpatialPoints::Positions { positions, .. }) => e.forward((**positions).clone()),
            (Self::Frequency(_), SpatialPoints::Lookup(_)) => {
                panic!(
                    "a hash lookup given to the frequency encoding: prepare points with the encoding that reads them"
                )
            }
        }
    }
}

/// Positions `[n · 3]` uploaded as `[n, 3]`.
pub(crate) fn positions(points: &[f32], device: &Device) -> SpatialPoints {
    let count = points.len() / 3;
    let data = TensorData::new(points[..count * 3].to_vec(), [count, 3]);
    SpatialPoints::Positions { count, positions: Box::new(Tensor::from_data(data, device)) }
}

/// [`Module`] for [`SpatialEncoding`], delegating every method to the variant's module without
/// entering a module of the variant's name (see the module doc: checkpoint paths).
macro_rules! transparent_enum_module {
    ($name:ident { $($variant:ident),+ }) => {
        impl Module for $name {
            fn collect_devices(&self, devices: Devices) -> Devices {
                match self { $(Self::$variant(m) => m.collect_devices(devices),)+ }
            }
            fn fork(self, device: &Device) -> Self {
                match self { $(Self::$variant(m) => Self::$variant(m.fork(device)),)+ }
            }
            fn to_device(self, device: &Device) -> Self {
                match self { $(Self::$variant(m) => Self::$variant(m.to_device(device)),)+ }
            }
            fn train(self) -> Self {
                match self { $(Self::$variant(m) => Self::$variant(m.train()),)+ }
            }
            fn valid(&self) -> Self {
                match self { $(Self::$variant(m) => Self::$variant(m.valid()),)+ }
            }
            fn materialize(self) -> Self {
                match self { $(Self::$variant(m) => Self::$variant(m.materialize()),)+ }
            }
            fn num_params(&self) -> usize {
                match self { $(Self::$variant(m) => Module::num_params(m),)+ }
            }
            fn visit<V: ModuleVisitor>(&self, visitor: &mut V) {
                match self { $(Self::$variant(m) => m.visit(visitor),)+ }
            }
            fn map<M: ModuleMapper>(self, mapper: &mut M) -> Self {
                match self { $(Self::$variant(m) => Self::$variant(m.map(mapper)),)+ }
            }
        }

        impl ModuleDisplayDefault for $name {
            fn content(&self, content: Content) -> Option<Content> {
                match self { $(Self::$variant(m) => content.add_single(m).optional(),)+ }
            }
            fn num_params(&self) -> usize {
                Module::num_params(self)
            }
        }

        impl ModuleDisplay for $name {}
    };
}

transparent_enum_module!(SpatialEncoding { Hash, Frequency });

#[cfg(test)]
mod tests {
    use super::*;

    /// The parameter paths a module's record uses.
    fn paths<M: Module>(m: &M) -> Vec<String> {
        #[derive(Default)]
        struct Paths(Vec<String>, Vec<String>);
        impl ModuleVisitor for Paths {
            fn enter_module(&mut self, name: &str, _: &str) {
                self.1.push(name.to_owned());
            }
            fn exit_module(&mut self, _: &str, _: &str) {
                self.1.pop();
            }
            fn visit_float<const D: usize>(&mut self, _: &burn::module::Param<Tensor<D>>) {
                self.0.push(self.1.join("."));
            }
        }
        let mut p = Paths::default();
        m.visit(&mut p);
        p.0
    }

    #[derive(Module, Debug)]
    struct WithHash {
        position_encoding: HashEncoding,
    }

    #[derive(Module, Debug)]
    struct WithSpatial {
        position_encoding: SpatialEncoding,
    }

    #[test]
    fn the_enum_adds_nothing_to_the_record_paths_so_old_weights_load() {
        let device = Device::flex();
        let config = HashEncodingConfig::new().with_levels(2).with_log2_table(10).with_finest_resolution(32);
        let old = WithHash { position_encoding: config.clone().with_seed(3).init(&device) };
        let new = WithSpatial { position_encoding: SpatialEncodingConfig::Hash(config).init(9, &device) };
        assert_eq!(paths(&old), vec!["position_encoding.table".to_owned()]);
        assert_eq!(paths(&new), paths(&old));
        // A record of the field that held the hash grid itself loads into the enum's field.
        let record = old.clone().into_record();
        let loaded = new.try_load_record(record).expect("the old record loads");
        let SpatialEncoding::Hash(h) = &loaded.position_encoding else { panic!("hash") };
        let want = old.position_encoding.table.val().into_data();
        h.table.val().into_data().assert_eq(&want, true);
    }

    #[test]
    fn the_frequency_encoding_is_gamma_of_the_box_normalised_position() {
        let device = Device::flex();
        let c = BoxFrequencyConfig {
            frequencies: 2,
            aabb_min: [0.0, -2.0, 1.0],
            aabb_max: [2.0, 2.0, 3.0],
            kernels: Kernels::Tensor,
        };
        let enc = SpatialEncodingConfig::Frequency(c.clone()).init(0, &device);
        assert_eq!(enc.output_dim(), 3 + 2 * 2 * 3);
        assert_eq!(enc.output_dim(), SpatialEncodingConfig::Frequency(c).output_dim());
        assert_eq!(Module::num_params(&enc), 0);
        let x = [1.5f32, 1.0, 1.25];
        let got = enc.forward_points(&enc.prepare(&x)).into_data().convert::<f32>().iter::<f32>().collect::<Vec<_>>();
        // u = 2 (x − min)/(max − min) − 1, then [u, sin(πu), cos(πu), sin(2πu), cos(2πu)].
        let u = [0.5f32, 0.5, -0.75];
        let pi = std::f32::consts::PI;
        let mut want = u.to_vec();
        for k in 0..2 {
            let f = pi * 2f32.powi(k);
            want.extend(u.map(|v| (f * v).sin()));
            want.extend(u.map(|v| (f * v).cos()));
        }
        for (g, w) in got.iter().zip(&want) {
            assert!((g - w).abs() < 1e-5, "{got:?} against {want:?}");
        }
        assert!(enc.forward_points(&enc.prepare(&[])).dims() == [0, 15]);
    }

    #[test]
    fn the_config_knows_the_width_and_parameters_of_what_it_builds() {
        let device = Device::flex();
        let hash = HashEncodingConfig::new().with_levels(3).with_features(4).with_log2_table(11);
        let c = SpatialEncodingConfig::Hash(hash);
        let built = c.init(0, &device);
        assert_eq!(c.output_dim(), built.output_dim());
        assert_eq!(c.num_params(), Module::num_params(&built));
    }
}
