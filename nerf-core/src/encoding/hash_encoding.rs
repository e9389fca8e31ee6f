//! Multiresolution hash encoding (Müller et al., instant-ngp, SIGGRAPH 2022).
//!
//! A point `x` of the box `[aabb_min, aabb_max]` is mapped to `u = (x − min)/(max − min) ∈ [0,1]³`.
//! Level `l` of `L` has resolution `N_l = ⌊N_min · bˡ⌋` with `b = exp((ln N_max − ln N_min)/(L − 1))`,
//! i.e. `N_l` cells and `N_l + 1` vertices per axis. Its 8 corner vertices `v = ⌊u·N_l⌋ + {0,1}³`
//! index a table of `F`-dimensional features:
//! - **dense** when the level's `(N_l + 1)³` vertices fit: `v_x + v_y (N_l+1) + v_z (N_l+1)²`;
//! - **hashed** otherwise: `(v_x · 1 ⊕ v_y · 2654435761 ⊕ v_z · 805459861) mod 2^T` (the paper's
//!   primes, in wrapping `u32` arithmetic).
//!
//! Each level's table holds `min(2^T, (N_l + 1)³)` rows, so coarse levels cost only what they
//! use. The level's feature is the trilinear interpolation of its 8 corners; the output
//! concatenates the levels, level-major: `[f_0 (F values), f_1, …]`, dimension `L·F`.
//!
//! Indices and trilinear weights depend only on the positions, which never need gradients in
//! NeRF. Two implementations (`kernels`): **fused** (the default), one backend-extension op
//! from device positions to features with a hand-written backward ([`crate::kernels::hash_encode`]);
//! and **tensor**, the oracle: indices and weights computed on the CPU ([`HashEncoding::lookup`],
//! plain Rust, identical on every backend), the table read with `select` (in chunks, see
//! `chunked_select`), its backward (a scatter-add into the table) the backend's autodiff.

use super::spatial_encoding::{SpatialPoints, positions};
use crate::kernels::{Kernels, hash_encode};
use crate::ops::chunked_select::select_rows;
use burn::module::Param;
use burn::prelude::*;
use nerf_data::Rng;

/// The paper's hashing primes (the first is 1, keeping x-coherence).
const PRIMES: [u32; 3] = [1, 2_654_435_761, 805_459_861];

/// Configuration of [`HashEncoding`].
#[derive(Config, Debug, PartialEq)]
pub struct HashEncodingConfig {
    /// Number of levels `L`.
    #[config(default = 16)]
    pub levels: usize,
    /// Features per level `F`.
    #[config(default = 2)]
    pub features: usize,
    /// `T`: at most `2^T` rows per level.
    #[config(default = 19)]
    pub log2_table: u32,
    /// Coarsest resolution `N_min` (cells per axis).
    #[config(default = 16)]
    pub base_resolution: usize,
    /// Finest resolution `N_max`.
    #[config(default = 2048)]
    pub finest_resolution: usize,
    /// The box mapped onto the unit cube.
    #[config(default = "[-1.0, -1.0, -1.0]")]
    pub aabb_min: [f32; 3],
    #[config(default = "[1.0, 1.0, 1.0]")]
    pub aabb_max: [f32; 3],
    /// Table entries start as `U(−init_scale, init_scale)` (the paper: 1e-4).
    #[config(default = 1e-4)]
    pub init_scale: f32,
    /// Seed of the CPU draw of the table.
    #[config(default = 0)]
    pub seed: u64,
    /// The fused kernel ([`crate::kernels::hash_encode`]) or the tensor-op path.
    #[config(default = "Kernels::Fused")]
    pub kernels: Kernels,
}

/// One level's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HashLevel {
    /// Cells per axis `N_l`.
    pub resolution: usize,
    /// Rows of this level's table.
    pub rows: usize,
    /// First row of this level in the stacked table.
    pub offset: usize,
    /// Whether vertices index the table directly (no hashing, no collisions).
    pub dense: bool,
}

impl HashEncodingConfig {
    /// The levels this configuration describes.
    pub fn level_layout(&self) -> Vec<HashLevel> {
        let l = self.levels.max(1);
        let (n_min, n_max) = (self.base_resolution.max(1) as f64, self.finest_resolution.max(1) as f64);
        let growth = if l > 1 { ((n_max.ln() - n_min.ln()) / (l - 1) as f64).exp() } else { 1.0 };
        let cap = 1usize << self.log2_table;
        let mut offset = 0;
        (0..l)
            .map(|i| {
                // The small epsilon keeps exact powers (16·2 = 32) from flooring to 31.
                let resolution = ((n_min * growth.powi(i as i32)) + 1e-6).floor().max(1.0) as usize;
                // Checked: a resolution of millions has more vertices than a usize holds.
                let vertices = (resolution + 1).checked_pow(3).filter(|v| *v <= cap);
                let dense = vertices.is_some();
                let rows = vertices.unwrap_or(cap);
                let level = HashLevel { resolution, rows, offset, dense };
                offset += rows;
                level
            })
            .collect()
    }

    /// Rows of the stacked table.
    pub fn table_rows(&self) -> usize {
        self.level_layout().iter().map(|l| l.rows).sum()
    }

    /// Draws the table on the CPU from `seed` and builds the encoding.
    pub fn init(&self, device: &Device) -> HashEncoding {
        let layout = self.level_layout();
        let rows = layout.iter().map(|l| l.rows).sum::<usize>();
        let mut rng = Rng::new(self.seed, 0x6861_7368); // stream "hash"
        let s = f64::from(self.init_scale);
        let values: Vec<f32> = (0..rows * self.features).map(|_| rng.uniform_in(-s, s) as f32).collect();
        let table = Tensor::<2>::from_data(TensorData::new(values, [rows, self.features]), device);
        HashEncoding {
            table: Param::from_tensor(table),
            features: self.features,
            resolutions: layout.iter().map(|l| l.resolution).collect(),
            rows: layout.iter().map(|l| l.rows).collect(),
            offsets: layout.iter().map(|l| l.offset).collect(),
            dense: layout.iter().map(|l| l.dense).collect(),
            aabb_min: self.aabb_min.to_vec(),
            aabb_max: self.aabb_max.to_vec(),
            kernels: self.kernels,
        }
    }
}

/// Table rows and trilinear weights for a set of points: `8` corners per level per point.
#[derive(Debug, Clone, PartialEq)]
pub struct HashLookup {
    /// Points looked up.
    pub points: usize,
    /// `[points · L · 8]` rows of the stacked table (`i32`: uploads without conversion on
    /// backends whose integers are 32-bit; tables stay far below 2³¹ rows).
    pub rows: Vec<i32>,
    /// `[points · L · 8]` trilinear weights (each point's 8 per level sum to 1).
    pub weights: Vec<f32>,
}

/// The encoding's geometry without its table: what a lookup needs (and what the fused kernel,
/// [`crate::kernels::hash_encode`], takes along).
#[derive(Debug, Clone, PartialEq)]
pub struct HashGeometry {
    /// Features per level `F`.
    pub features: usize,
    /// Per level: cells per axis, rows, first row in the stacked table, dense or hashed.
    pub levels: Vec<HashLevel>,
    pub aabb_min: [f32; 3],
    pub aabb_max: [f32; 3],
}

impl HashGeometry {
    /// Rows of the stacked table.
    pub fn table_rows(&self) -> usize {
        self.levels.iter().map(|l| l.rows).sum()
    }

    /// The unit-cube coordinate of a point (clamped into `[0, 1]`).
    pub fn normalise(&self, p: [f32; 3]) -> [f32; 3] {
        std::array::from_fn(|a| ((p[a] - self.aabb_min[a]) / (self.aabb_max[a] - self.aabb_min[a])).clamp(0.0, 1.0))
    }

    /// Row of vertex `v` of level `level` in the stacked table: the dense index or the spatial
    /// hash, plus the level's offset.
    pub fn vertex_row(&self, level: usize, v: [u32; 3]) -> usize {
        let lv = &self.levels[level];
        let n = lv.resolution as u32 + 1;
        let local = if lv.dense {
            (v[0] + n * (v[1] + n * v[2])) as usize
        } else {
            let h =
                (v[0].wrapping_mul(PRIMES[0]) ^ v[1].wrapping_mul(PRIMES[1]) ^ v[2].wrapping_mul(PRIMES[2])) as usize;
            // Hashed levels hold 2^T rows: the modulo is a mask (a division costs more than the
            // rest of the hash).
            if lv.rows.is_power_of_two() { h & (lv.rows - 1) } else { h % lv.rows }
        };
        lv.offset + local
    }

    /// The 8 corner rows of level `level` around the unit-cube point `u`, and their trilinear
    /// weights (corner bit `a` set: `+1` along axis `a`, weight `frac`, else `1 − frac`).
    ///
    /// The rows are [`vertex_row`](Self::vertex_row)'s, computed per axis first: the dense
    /// index `x + n·y + n²·z` and the hash `x·π₁ ⊕ y·π₂ ⊕ z·π₃` both split into one term per
    /// axis, two values each, so a corner is two adds or two xors (the fused kernels compute
    /// this for every point and level, the largest arithmetic of an encoding).
    #[inline]
    pub fn corners(&self, level: usize, u: [f32; 3]) -> ([usize; 8], [f32; 8]) {
        let lv = &self.levels[level];
        let res = lv.resolution;
        let mut base = [0u32; 3];
        let mut frac = [0f32; 3];
        for a in 0..3 {
            let x = u[a] * res as f32;
            // `x ≥ 0`: the cast truncates, which is the floor.
            let i = (x as usize).min(res - 1);
            base[a] = i as u32;
            frac[a] = x - i as f32;
        }
        // Per axis, the lower and the upper vertex: their weights and their terms of the row.
        let axis_weights: [[f32; 2]; 3] = std::array::from_fn(|a| [1.0 - frac[a], frac[a]]);
        let terms: [[u32; 2]; 3] = if lv.dense {
            let n = res as u32 + 1;
            let stride = [1, n, n * n];
            std::array::from_fn(|a| [base[a] * stride[a], (base[a] + 1) * stride[a]])
        } else {
            std::array::from_fn(|a| [base[a].wrapping_mul(PRIMES[a]), (base[a] + 1).wrapping_mul(PRIMES[a])])
        };
        let bits = |corner: usize| [corner & 1, corner >> 1 & 1, corner >> 2 & 1];
        let weights: [f32; 8] = std::array::from_fn(|corner| {
            let [x, y, z] = bits(corner);
            axis_weights[0][x] * axis_weights[1][y] * axis_weights[2][z]
        });
        let local: [u32; 8] = std::array::from_fn(|corner| {
            let [x, y, z] = bits(corner);
            let (x, y, z) = (terms[0][x], terms[1][y], terms[2][z]);
            if lv.dense { x + y + z } else { x ^ y ^ z }
        });
        // Hashed levels hold 2^T rows: the modulo is a mask (a division costs more than the
        // rest of the hash).
        let rows = match (lv.dense, lv.rows.is_power_of_two()) {
            (true, _) => local.map(|i| lv.offset + i as usize),
            (false, true) => local.map(|h| lv.offset + (h as usize & (lv.rows - 1))),
            (false, false) => local.map(|h| lv.offset + h as usize % lv.rows),
        };
        (rows, weights)
    }
}

/// The multiresolution hash encoding: a table `[rows, F]` as a trainable parameter.
#[derive(Module, Debug)]
pub struct HashEncoding {
    /// `[Σ_l rows_l, F]` the stacked per-level feature tables.
    pub table: Param<Tensor<2>>,
    features: usize,
    resolutions: Vec<usize>,
    rows: Vec<usize>,
    offsets: Vec<usize>,
    dense: Vec<bool>,
    aabb_min: Vec<f32>,
    aabb_max: Vec<f32>,
    #[module(skip)]
    kernels: Kernels,
}

impl HashEncoding {
    /// Output dimension `L·F`.
    pub fn output_dim(&self) -> usize {
        self.resolutions.len() * self.features
    }

    /// Number of levels.
    pub fn levels(&self) -> usize {
        self.resolutions.len()
    }

    /// The levels' geometry.
    pub fn level_layout(&self) -> Vec<HashLevel> {
        (0..self.levels())
            .map(|i| HashLevel {
                resolution: self.resolutions[i],
                rows: self.rows[i],
                offset: self.offsets[i],
                dense: self.dense[i],
            })
            .collect()
    }

    /// The encoding's geometry (everything but the table).
    pub fn geometry(&self) -> HashGeometry {
        HashGeometry {
            features: self.features,
            levels: self.level_layout(),
            aabb_min: [self.aabb_min[0], self.aabb_min[1], self.aabb_min[2]],
            aabb_max: [self.aabb_max[0], self.aabb_max[1], self.aabb_max[2]],
        }
    }

    /// Row of vertex `v` in level `level` (dense index or spatial hash), plus the level's offset.
    pub fn vertex_row(&self, level: usize, v: [u32; 3]) -> usize {
        self.geometry().vertex_row(level, v)
    }

    /// The unit-cube coordinate of a point (clamped into `[0, 1]`).
    pub fn normalise(&self, p: [f32; 3]) -> [f32; 3] {
        self.geometry().normalise(p)
    }

    /// Rows and trilinear weights of `points` `[n · 3]` (CPU, backend-independent).
    pub fn lookup(&self, points: &[f32]) -> HashLookup {
        let geometry = self.geometry();
        let n = points.len() / 3;
        let l = self.levels();
        let mut rows = Vec::with_capacity(n * l * 8);
        let mut weights = Vec::with_capacity(n * l * 8);
        for p in points.chunks_exact(3) {
            let u = geometry.normalise([p[0], p[1], p[2]]);
            for level in 0..l {
                let (r, w) = geometry.corners(level, u);
                rows.extend(r.iter().map(|r| *r as i32));
                weights.extend_from_slice(&w);
            }
        }
        HashLookup { points: n, rows, weights }
    }

    /// Which implementation [`forward_points`](Self::forward_points) runs.
    pub fn kernels(&self) -> Kernels {
        self.kernels
    }

    /// Readies `points` `[n · 3]` for [`forward_points`](Self::forward_points): the host lookup
    /// for the tensor path, an upload of the positions for the fused kernel.
    pub fn prepare(&self, points: &[f32]) -> SpatialPoints {
        match self.kernels {
            Kernels::Tensor => SpatialPoints::Lookup(self.lookup(points)),
            Kernels::Fused => positions(points, &self.table.device()),
        }
    }

    /// Encodes prepared points.
    ///
    /// # Shapes
    /// - returns `[points.len(), L·F]`
    pub fn forward_points(&self, points: &SpatialPoints) -> Tensor<2> {
        match points {
            SpatialPoints::Lookup(lookup) => self.forward_lookup(lookup),
            SpatialPoints::Positions { count: 0, .. } => Tensor::zeros([0, self.output_dim()], &self.table.device()),
            SpatialPoints::Positions { positions, .. } => {
                hash_encode(self.table.val(), (**positions).clone(), &self.geometry())
            }
        }
    }

    /// Encodes looked-up points.
    ///
    /// # Shapes
    /// - returns `[lookup.points, L·F]`
    pub fn forward_lookup(&self, lookup: &HashLookup) -> Tensor<2> {
        let device = self.table.device();
        let (n, l, f) = (lookup.points, self.levels(), self.features);
        if n == 0 {
            return Tensor::zeros([0, l * f], &device);
        }
        let w = Tensor::<2>::from_data(TensorData::new(lookup.weights.clone(), [n * l * 8, 1]), &device);
        let corners = select_rows(self.table.val(), &lookup.rows) * w; // [n·L·8, F]
        corners.reshape([n * l, 8, f]).sum_dim(1).reshape([n, l * f])
    }

    /// Encodes points `[n · 3]` (CPU positions) with the configured kernels.
    ///
    /// # Shapes
    /// - returns `[n, L·F]`
    pub fn forward(&self, points: &[f32]) -> Tensor<2> {
        self.forward_points(&self.prepare(points))
    }

    /// Rows per level that `lookups` touched (the table entries a scene actually uses).
    pub fn used_rows(&self, touched: &[bool]) -> Vec<usize> {
        self.level_layout()
            .iter()
            .map(|lv| touched[lv.offset..lv.offset + lv.rows].iter().filter(|t| **t).count())
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_follows_the_growth_factor_and_caps_rows() {
        let c = HashEncodingConfig::new()
            .with_levels(5)
            .with_base_resolution(16)
            .with_finest_resolution(256)
            .with_log2_table(14);
        let lv = c.level_layout();
        assert_eq!(lv.iter().map(|l| l.resolution).collect::<Vec<_>>(), vec![16, 32, 64, 128, 256]);
        // 17³ = 4913 ≤ 2^14 is dense; 33³ = 35937 > 16384 is hashed.
        assert!(lv[0].dense && !lv[1].dense);
        assert_eq!(lv[0].rows, 4913);
        assert_eq!(lv[1].rows, 16384);
        assert_eq!(lv[2].offset, 4913 + 16384);
        assert_eq!(c.table_rows(), 4913 + 4 * 16384);
    }

    /// `corners` splits the row and the weight per axis; the oracle is their definition: the
    /// row of each corner vertex by `vertex_row`, the weight as the product of the axes'
    /// `frac` or `1 − frac`, multiplied in axis order (so equal bit for bit), on dense and
    /// hashed levels, at the box's faces too (`u = 0`, `u = 1`: the last cell, `frac = 1`).
    #[test]
    fn corners_are_the_vertex_rows_and_weights_by_definition() {
        let g = HashEncodingConfig::new()
            .with_levels(6)
            .with_base_resolution(4)
            .with_finest_resolution(200)
            .with_log2_table(12)
            .init(&Device::flex())
            .geometry();
        assert!(g.levels[0].dense && !g.levels[5].dense);
        let mut rng = Rng::new(5, 6);
        let mut units: Vec<[f32; 3]> = (0..400).map(|_| std::array::from_fn(|_| rng.uniform() as f32)).collect();
        units.extend([[0.0; 3], [1.0; 3], [0.0, 1.0, 0.5]]);
        for (level, lv) in g.levels.iter().enumerate() {
            for u in &units {
                let (rows, weights) = g.corners(level, *u);
                let x = u.map(|c| c * lv.resolution as f32);
                let base = x.map(|c| (c as usize).min(lv.resolution - 1) as u32);
                for corner in 0..8 {
                    let v: [u32; 3] = std::array::from_fn(|a| base[a] + (corner >> a & 1) as u32);
                    assert_eq!(rows[corner], g.vertex_row(level, v), "level {level} u {u:?} corner {corner}");
                    let mut w = 1.0f32;
                    for a in 0..3 {
                        let frac = x[a] - base[a] as f32;
                        w *= if corner >> a & 1 == 1 { frac } else { 1.0 - frac };
                    }
                    assert_eq!(weights[corner].to_bits(), w.to_bits(), "level {level} u {u:?} corner {corner}");
                }
            }
        }
    }

    #[test]
    fn weights_are_a_partition_of_unity_and_rows_stay_in_their_level() {
        let enc = HashEncodingConfig::new()
            .with_levels(4)
            .with_finest_resolution(100)
            .with_log2_table(12)
            .init(&Device::flex());
        let mut rng = Rng::new(3, 4);
        let pts: Vec<f32> = (0..300).map(|_| rng.uniform_in(-1.2, 1.2) as f32).collect();
        let lk = enc.lookup(&pts);
        let layout = enc.level_layout();
        for (k, chunk) in lk.weights.chunks_exact(8).enumerate() {
            let s: f32 = chunk.iter().sum();
            assert!((s - 1.0).abs() < 1e-5, "{s}");
            let lv = layout[k % 4];
            for r in &lk.rows[k * 8..k * 8 + 8] {
                assert!((*r as usize) >= lv.offset && (*r as usize) < lv.offset + lv.rows);
            }
        }
    }
}
