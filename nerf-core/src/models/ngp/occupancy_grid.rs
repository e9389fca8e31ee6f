//! The occupancy grid (instant-ngp §4; nerfacc): a coarse `G³` grid over the scene box that
//! remembers where the field has density, so the ray marcher skips empty space.
//!
//! Each cell keeps a running density `ρ_c`. An update evaluates the field at one jittered point
//! in each chosen cell, then sets `ρ_c ← max(decay · ρ_c, σ(point))` for those cells and
//! `ρ_c ← decay · ρ_c` for the rest. A cell is **occupied** when `ρ_c > min(threshold, mean ρ)`;
//! `threshold` is a density (instant-ngp: optical thickness 0.01 per marching step, i.e.
//! `0.01 / step`), and the mean rule keeps a young, low-density field from being emptied. Before
//! the first update every cell is occupied. The grid lives on the CPU (the marcher reads it per
//! sample) and is saved with each checkpoint.
//!
//! Cells no training camera sees ([`mark_unseen`](OccupancyGrid::mark_unseen), from
//! `models/ngp/visibility.rs`) hold the density −1 (instant-ngp's `mark_untrained_density_grid`,
//! nerfacc's `mark_invisible_cells`): never occupied, never evaluated, left out of the mean.
//! Nothing trains the field there, so whatever density its hash rows give such a cell (rows it
//! shares with seen cells) would otherwise keep it occupied: fog that no photo constrains.
//! The −1 is part of the densities a checkpoint saves.

use nerf_data::Aabb;

use crate::models::ngp::empty_blocks::EmptyBlocks;

use nerf_data::Rng;

/// A `resolution³` occupancy grid over `aabb`. Cell `(i, j, k)` is at `i + G(j + G k)`.
#[derive(Debug, Clone, PartialEq)]
pub struct OccupancyGrid {
    pub resolution: usize,
    pub aabb: Aabb,
    /// Running density per cell.
    pub density: Vec<f32>,
    /// Whether each cell is occupied (derived from `density`, see the module doc; read it with
    /// [`occupied`](Self::occupied)).
    occupied: Vec<bool>,
    /// The empty blocks of `occupied`, kept in step with it (the marcher's skips).
    blocks: EmptyBlocks,
    /// Density above which a cell is occupied (lowered to the mean density while that is smaller).
    pub threshold: f32,
    /// Decay of the running density per update.
    pub decay: f32,
    /// Updates done so far.
    pub updates: usize,
}

/// The cell of a `resolution³` grid over `aabb` holding `p` (`i + G(j + G k)`), or `None`
/// outside the box.
pub fn cell_index(aabb: &Aabb, resolution: usize, p: [f32; 3]) -> Option<usize> {
    let g = resolution;
    let mut idx = [0usize; 3];
    for a in 0..3 {
        let u = (p[a] - aabb.min[a]) / (aabb.max[a] - aabb.min[a]);
        if !(0.0..=1.0).contains(&u) {
            return None;
        }
        idx[a] = ((u * g as f32) as usize).min(g - 1);
    }
    Some(idx[0] + g * (idx[1] + g * idx[2]))
}

/// The cells an update evaluates and one point in each.
#[derive(Debug, Clone, PartialEq)]
pub struct GridQuery {
    pub cells: Vec<usize>,
    /// `[cells · 3]` a uniform random point inside each cell.
    pub points: Vec<f32>,
}

impl OccupancyGrid {
    /// A grid with every cell occupied.
    pub fn new(resolution: usize, aabb: Aabb, threshold: f32, decay: f32) -> Self {
        let n = resolution.max(1).pow(3);
        Self {
            resolution: resolution.max(1),
            aabb,
            density: vec![0.0; n],
            occupied: vec![true; n],
            blocks: EmptyBlocks::new(aabb, resolution.max(1), |_| true),
            threshold,
            decay,
            updates: 0,
        }
    }

    /// Number of cells.
    pub fn cells(&self) -> usize {
        self.density.len()
    }

    /// Edge lengths of one cell.
    pub fn cell_size(&self) -> [f32; 3] {
        std::array::from_fn(|a| (self.aabb.max[a] - self.aabb.min[a]) / self.resolution as f32)
    }

    /// The cell holding `p`, or `None` outside the box.
    pub fn cell_of(&self, p: [f32; 3]) -> Option<usize> {
        cell_index(&self.aabb, self.resolution, p)
    }

    /// Whether each cell is occupied, `[cells]`.
    pub fn occupied(&self) -> &[bool] {
        &self.occupied
    }

    /// The empty blocks of the occupied cells.
    pub fn blocks(&self) -> &EmptyBlocks {
        &self.blocks
    }

    /// Sets which cells are occupied, as `occupied(c)`, without touching the densities (tests
    /// and tools that need a given grid; an update recomputes it from the densities).
    pub fn set_occupied(&mut self, occupied: impl FnMut(usize) -> bool) {
        self.occupied = (0..self.cells()).map(occupied).collect();
        self.rebuild_blocks();
    }

    fn rebuild_blocks(&mut self) {
        let occupied = &self.occupied;
        self.blocks = EmptyBlocks::new(self.aabb, self.resolution, |c| occupied[c]);
    }

    /// Whether `p` lies in an occupied cell (false outside the box).
    pub fn is_occupied(&self, p: [f32; 3]) -> bool {
        self.cell_of(p).is_some_and(|c| self.occupied[c])
    }

    /// `occupied` as bits, 32 cells a word: cell `c` is bit `c % 32` of word `c / 32` (what the
    /// device marcher reads: 4 KiB for a 32³ grid, 256 KiB for 128³).
    pub fn occupied_bits(&self) -> Vec<u32> {
        let mut bits = vec![0u32; self.cells().div_ceil(32)];
        for (c, _) in self.occupied.iter().enumerate().filter(|(_, o)| **o) {
            bits[c / 32] |= 1 << (c % 32);
        }
        bits
    }

    /// The lower corner of cell `c`.
    pub fn cell_corner(&self, c: usize) -> [f32; 3] {
        let g = self.resolution;
        let idx = [c % g, (c / g) % g, c / (g * g)];
        let size = self.cell_size();
        std::array::from_fn(|a| self.aabb.min[a] + idx[a] as f32 * size[a])
    }

    /// Marks the cells `seen` says no training camera sees as unseen (density −1, see the
    /// module doc). `seen` has one entry per cell.
    pub fn mark_unseen(&mut self, seen: &[bool]) {
        for (d, s) in self.density.iter_mut().zip(seen) {
            if !s {
                *d = -1.0;
            }
        }
        self.refresh();
    }

    /// Cells marked unseen.
    pub fn unseen_cells(&self) -> usize {
        self.density.iter().filter(|d| **d < 0.0).count()
    }

    /// The cells to evaluate next: all seen cells for the first `warmup` updates, then every
    /// occupied cell plus each other seen cell with probability `fraction`; one jittered point
    /// each.
    pub fn query(&self, rng: &mut Rng, warmup: usize, fraction: f64) -> GridQuery {
        let all = self.updates < warmup;
        let size = self.cell_size();
        let mut cells = Vec::new();
        let mut points = Vec::new();
        for c in 0..self.cells() {
            if self.density[c] < 0.0 {
                continue;
            }
            if all || self.occupied[c] || rng.uniform() < fraction {
                let corner = self.cell_corner(c);
                cells.push(c);
                for a in 0..3 {
                    points.push(corner[a] + rng.uniform() as f32 * size[a]);
                }
            }
        }
        GridQuery { cells, points }
    }

    /// The probability [`query`](Self::query) should draw each unoccupied seen cell with so
    /// that it measures `fraction` of them but at most `max_cells` (0: no cap) on average. The
    /// cap keeps an update's cost from growing with the grid: at 128³ a quarter of the empty
    /// cells is half a million density evaluations, several training steps' worth on a CPU;
    /// nerfacc and instant-ngp measure a quarter on a GPU, where it is cheap.
    pub fn capped_fraction(&self, fraction: f64, max_cells: usize) -> f64 {
        let others = self.cells() - self.occupied_cells() - self.unseen_cells();
        if max_cells == 0 || others == 0 { fraction } else { fraction.min(max_cells as f64 / others as f64) }
    }

    /// Folds the densities `sigma` measured at `query`'s points into the grid.
    pub fn apply(&mut self, query: &GridQuery, sigma: &[f32]) {
        for d in self.density.iter_mut().filter(|d| **d > 0.0) {
            *d *= self.decay;
        }
        for (c, s) in query.cells.iter().zip(sigma) {
            let s = if s.is_finite() { s.max(0.0) } else { f32::MAX };
            if self.density[*c] >= 0.0 {
                self.density[*c] = self.density[*c].max(s);
            }
        }
        self.updates += 1;
        self.refresh();
    }

    /// The effective threshold: `min(threshold, mean density of the seen cells)`.
    pub fn effective_threshold(&self) -> f32 {
        let (sum, n) =
            self.density.iter().filter(|d| **d >= 0.0).fold((0.0f64, 0usize), |(s, n), d| (s + f64::from(*d), n + 1));
        self.threshold.min((sum / n.max(1) as f64) as f32)
    }

    /// Recomputes `occupied` from `density` (every seen cell occupied before the first update).
    pub fn refresh(&mut self) {
        if self.updates == 0 {
            for (o, d) in self.occupied.iter_mut().zip(&self.density) {
                *o = *d >= 0.0;
            }
        } else {
            let thr = self.effective_threshold();
            for (o, d) in self.occupied.iter_mut().zip(&self.density) {
                *o = *d > thr;
            }
        }
        self.rebuild_blocks();
    }

    /// Occupied cells.
    pub fn occupied_cells(&self) -> usize {
        self.occupied.iter().filter(|o| **o).count()
    }

    /// The densities as little-endian bytes (the checkpoint format).
    pub fn density_bytes(&self) -> Vec<u8> {
        self.density.iter().flat_map(|d| d.to_le_bytes()).collect()
    }

    /// Restores densities from [`density_bytes`](Self::density_bytes) and the update count;
    /// `None` when the byte count does not match the grid.
    pub fn restore(&mut self, bytes: &[u8], updates: usize) -> Option<()> {
        if bytes.len() != self.cells() * 4 {
            return None;
        }
        for (d, b) in self.density.iter_mut().zip(bytes.chunks_exact(4)) {
            *d = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
        }
        self.updates = updates;
        self.refresh();
        Some(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A known field, constant on each cell of an 8³ grid over [-1, 1]³: a ball of cells.
    fn field(grid: &OccupancyGrid, p: [f32; 3], scale: f32) -> f32 {
        let c = grid.cell_of(p).expect("inside");
        let q = grid.cell_corner(c);
        let r2: f32 = q.iter().map(|v| (v + 0.125) * (v + 0.125)).sum();
        if r2 < 0.5 { scale * (1.0 + r2) } else { scale * 1e-3 }
    }

    #[test]
    fn never_skips_a_cell_above_the_threshold() {
        let mut grid = OccupancyGrid::new(8, Aabb::cube(1.0), 0.5, 0.9);
        assert_eq!(grid.occupied_cells(), 512, "all occupied before the first update");
        let mut rng = Rng::new(5, 6);
        for round in 0..30 {
            // The field's density falls over time; the grid must follow it down slowly and
            // never mark empty a cell whose current density is above the threshold.
            let scale = if round < 10 { 4.0 } else { 0.4 };
            let q = grid.query(&mut rng, 2, 0.25);
            let sigma: Vec<f32> = q.points.chunks_exact(3).map(|p| field(&grid, [p[0], p[1], p[2]], scale)).collect();
            grid.apply(&q, &sigma);
            for c in 0..grid.cells() {
                let corner = grid.cell_corner(c);
                let centre = corner.map(|v| v + 0.125);
                let s = field(&grid, centre, scale);
                if s > grid.threshold {
                    assert!(grid.occupied[c], "round {round}: cell {c} with σ {s} was skipped");
                }
            }
        }
        // The ball stays occupied (mean rule) and empty space is skipped.
        let occ = grid.occupied_cells();
        assert!(occ > 0 && occ < 200, "{occ}");
    }

    #[test]
    fn unseen_cells_are_never_occupied_evaluated_or_averaged() {
        let mut grid = OccupancyGrid::new(4, Aabb::cube(1.0), 10.0, 0.5);
        let seen: Vec<bool> = (0..64).map(|c| c % 4 != 0).collect();
        grid.mark_unseen(&seen);
        assert_eq!((grid.unseen_cells(), grid.occupied_cells()), (16, 48), "unseen from the start");
        let mut rng = Rng::new(2, 2);
        let q = grid.query(&mut rng, 5, 1.0);
        assert!(q.cells.iter().all(|c| seen[*c]) && q.cells.len() == 48, "only seen cells are evaluated");
        // Seen cells at density 2 (mean 2 over the seen cells: the threshold is 2, not 1.5).
        grid.apply(&q, &vec![2.0; q.cells.len()]);
        assert!((grid.effective_threshold() - 2.0).abs() < 1e-6, "{}", grid.effective_threshold());
        let mut hot = grid.query(&mut rng, 5, 1.0);
        hot.cells.push(0); // a stray density for an unseen cell changes nothing
        let mut sigma = vec![3.0; hot.cells.len()];
        sigma[0] = 9.0;
        grid.apply(&hot, &sigma);
        assert_eq!(grid.density[0], -1.0);
        assert!(!grid.occupied[0]);
        let back = {
            let mut b = OccupancyGrid::new(4, Aabb::cube(1.0), 10.0, 0.5);
            b.restore(&grid.density_bytes(), grid.updates).expect("sizes");
            b
        };
        assert_eq!(back.unseen_cells(), 16, "checkpoints keep the mark");
    }

    /// The cap binds on a large empty grid (the expected draw is the cap: 1/4 of 64³ empty cells
    /// is 65 536, capped at 4 096) and not on a small one, and the drawn count follows it.
    #[test]
    fn the_unoccupied_cells_measured_per_update_are_capped() {
        let aabb = Aabb { min: [-1.0; 3], max: [1.0; 3] };
        let mut grid = OccupancyGrid::new(64, aabb, 0.01, 0.5);
        let every = grid.query(&mut Rng::new(0, 0), 1, 0.25);
        grid.apply(&every, &vec![0.0; every.cells.len()]);
        assert_eq!(grid.occupied_cells(), 0);
        let p = grid.capped_fraction(0.25, 4096);
        assert_eq!(p * grid.cells() as f64, 4096.0);
        assert_eq!(grid.capped_fraction(0.25, 0), 0.25);
        assert_eq!(grid.capped_fraction(0.25, 1 << 20), 0.25);
        let drawn = grid.query(&mut Rng::new(1, 0), 1, p).cells.len() as f64;
        // Binomial(262 144, p): standard deviation ≈ 64.
        assert!((drawn - 4096.0).abs() < 6.0 * 64.0, "{drawn} cells drawn");
    }

    #[test]
    fn density_bytes_round_trip() {
        let mut grid = OccupancyGrid::new(4, Aabb::cube(2.0), 0.1, 0.95);
        let mut rng = Rng::new(1, 1);
        let q = grid.query(&mut rng, 1, 0.0);
        let sigma: Vec<f32> = (0..q.cells.len()).map(|i| (i % 7) as f32 * 0.05).collect();
        grid.apply(&q, &sigma);
        let mut back = OccupancyGrid::new(4, Aabb::cube(2.0), 0.1, 0.95);
        back.restore(&grid.density_bytes(), grid.updates).expect("sizes match");
        assert_eq!(back, grid);
        assert!(back.restore(&[0u8; 12], 1).is_none());
    }

    #[test]
    fn cells_are_addressed_x_fastest() {
        let grid = OccupancyGrid::new(4, Aabb::cube(1.0), 0.1, 0.9);
        assert_eq!(grid.cell_of([-0.9, -0.9, -0.9]), Some(0));
        assert_eq!(grid.cell_of([-0.4, -0.9, -0.9]), Some(1));
        assert_eq!(grid.cell_of([-0.9, -0.4, -0.9]), Some(4));
        assert_eq!(grid.cell_of([-0.9, -0.9, -0.4]), Some(16));
        assert_eq!(grid.cell_of([1.0, 1.0, 1.0]), Some(63));
        assert_eq!(grid.cell_of([1.01, 0.0, 0.0]), None);
        assert_eq!(grid.cell_corner(21), [-0.5, -0.5, -0.5]);
    }
}
