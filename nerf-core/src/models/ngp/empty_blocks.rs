//! Empty blocks of an occupancy grid: how far a ray may go without asking the grid again
//! (instant-ngp §4's empty-space skipping, which steps over empty cells of its coarser mip
//! levels instead of testing every sample).
//!
//! The grid's cells are grouped in cubes of [`BLOCK`]³ cells (the last ones along an axis
//! clipped to the grid). A block is *empty* when none of its cells is occupied. From a point
//! `p` in an empty block, every point of the ray `p + x·u` with `x` below the distance to the
//! block's exit lies in that block, so in an unoccupied cell: the marcher
//! ([`BoundedRay::walk_skipping`](crate::models::ngp::BoundedRay::walk_skipping)) keeps
//! adding its steps without computing a position or reading the grid.
//!
//! In a block that holds an occupied cell, an unoccupied sample still clears the rest of its
//! own cell.
//!
//! **Exactness.** The skip must not change a single sample: the walk still takes every step
//! (`s += step`, the same floats) and only leaves out the test of steps whose midpoint lies
//! closer than the exit, a slack inside each face. Along each axis a midpoint's position and
//! its cell are monotone in the distance (rounding is monotone), so they cannot pass the block
//! any way but through an exit face; the slack (10⁻³ of a cell plus 32 ulps of the
//! coordinates) is two orders above the rounding of a position, and a midpoint inside it is
//! tested as before. The walk with skipping is pinned to the walk without it, sample for
//! sample, on random grids and rays (`ray_marcher.rs` tests) and to the CubeCL kernel, which
//! tests every step (tests/tests/ray_march.rs).

use nerf_data::Aabb;

/// Cells per block along each axis.
pub const BLOCK: usize = 8;

/// The part of the smallest cell width left untested before a block's exit.
pub const MARGIN: f32 = 1e-3;

/// Which blocks of a grid hold an occupied cell.
#[derive(Debug, Clone, PartialEq)]
pub struct EmptyBlocks {
    aabb: Aabb,
    /// Cells per axis of the grid.
    resolution: usize,
    /// Blocks per axis: `⌈resolution / BLOCK⌉`.
    blocks: usize,
    /// `[blocks³]`, x fastest: whether the block holds an occupied cell.
    occupied: Vec<bool>,
    /// [`MARGIN`] of the smallest cell width, in world units (see [`slack`](Self::slack)).
    margin: f32,
}

impl EmptyBlocks {
    /// The blocks of a `resolution³` grid over `aabb` whose cell `c` (`i + G(j + G k)`) is
    /// occupied when `occupied(c)`.
    pub fn new(aabb: Aabb, resolution: usize, occupied: impl Fn(usize) -> bool) -> Self {
        let g = resolution.max(1);
        let blocks = g.div_ceil(BLOCK);
        let mut set = vec![false; blocks * blocks * blocks];
        for k in 0..g {
            for j in 0..g {
                let row = g * (j + g * k);
                let base = blocks * (j / BLOCK + blocks * (k / BLOCK));
                for b in 0..blocks {
                    if !set[base + b] {
                        let (a, e) = (b * BLOCK, ((b + 1) * BLOCK).min(g));
                        set[base + b] = (row + a..row + e).any(&occupied);
                    }
                }
            }
        }
        let cell = (0..3).map(|a| (aabb.max[a] - aabb.min[a]) / g as f32).fold(f32::INFINITY, f32::min);
        Self { aabb, resolution: g, blocks, occupied: set, margin: MARGIN * cell }
    }

    /// Blocks holding an occupied cell.
    pub fn occupied_blocks(&self) -> usize {
        self.occupied.iter().filter(|o| **o).count()
    }

    /// For the ray through `p` along the unit direction `u`, where `p` is the point at
    /// distance `x` along it and lies in an **unoccupied** cell (the caller has tested it): a
    /// distance up to which every point of the ray lies in an unoccupied cell. The run ends
    /// [`slack`](Self::slack) short of the exit from `p`'s block when the block is empty, else
    /// from `p`'s cell; it is `x` itself when `p` is outside the box or that close to the exit.
    ///
    /// Along each axis the walk's positions (`o + mid·u` in floats) are monotone in `mid`, and
    /// so is the cell `cell_index` finds for them: a midpoint closer than the run's end stays
    /// within `p`'s block (or cell) along every axis.
    pub fn clear_until(&self, p: [f32; 3], u: [f32; 3], x: f32) -> f32 {
        let (g, min, max) = (self.resolution, self.aabb.min, self.aabb.max);
        let mut cell = [0usize; 3];
        for a in 0..3 {
            // As `cell_index` finds the cell.
            let v = (p[a] - min[a]) / (max[a] - min[a]);
            if !(0.0..=1.0).contains(&v) {
                return x;
            }
            cell[a] = ((v * g as f32) as usize).min(g - 1);
        }
        let block = cell.map(|c| c / BLOCK);
        let (lo, hi) = if self.occupied[block[0] + self.blocks * (block[1] + self.blocks * block[2])] {
            (cell, cell.map(|c| c + 1))
        } else {
            (block.map(|b| b * BLOCK), block.map(|b| ((b + 1) * BLOCK).min(g)))
        };
        let slack = self.slack(p, x);
        let mut exit = f32::INFINITY;
        for a in 0..3 {
            let face = |cells: usize| min[a] + cells as f32 * (max[a] - min[a]) / g as f32;
            if u[a] > 0.0 {
                exit = exit.min((face(hi[a]) - slack - p[a]) / u[a]);
            } else if u[a] < 0.0 {
                exit = exit.min((face(lo[a]) + slack - p[a]) / u[a]);
            }
        }
        x + exit.max(0.0)
    }

    /// How far inside a face (along its axis) a run stops: [`MARGIN`] of the smallest cell
    /// width plus 32 ulps of the size of the coordinates involved (`p`'s and the distance `x`
    /// travelled to it), two orders above the rounding of a position and of its cell.
    fn slack(&self, p: [f32; 3], x: f32) -> f32 {
        let size = p.iter().fold(x.abs(), |m, v| m + v.abs());
        self.margin + 4e-6 * size
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::models::ngp::occupancy_grid::cell_index;

    fn unit_box() -> Aabb {
        Aabb { min: [-1.0; 3], max: [1.0; 3] }
    }

    #[test]
    fn a_block_is_occupied_when_any_of_its_cells_is_and_partial_blocks_count() {
        // 20 cells an axis: blocks of 8, 8 and 4 cells.
        let g = 20;
        let only = cell_index(&unit_box(), g, [0.95, -0.95, 0.95]).unwrap();
        let blocks = EmptyBlocks::new(unit_box(), g, |c| c == only);
        assert_eq!(blocks.blocks, 3);
        assert_eq!(blocks.occupied_blocks(), 1);
        // Block (2, 0, 2), x fastest: 2 + 3·(0 + 3·2).
        assert!(blocks.occupied[20]);
        let none = EmptyBlocks::new(unit_box(), g, |_| false);
        assert_eq!(none.occupied_blocks(), 0);
    }

    #[test]
    fn the_run_ends_short_of_the_exit_of_an_empty_block_or_else_of_the_cell() {
        // 16 cells of 1/8: blocks of 8, the first block x ∈ [-1, 0). From x = -0.5 along +x
        // the block's exit is 0.5 away; along a diagonal the nearest face decides.
        let blocks = EmptyBlocks::new(unit_box(), 16, |_| false);
        let p = [-0.5, -0.9, -0.9];
        let along_x = blocks.clear_until(p, [1.0, 0.0, 0.0], 3.0);
        assert!((along_x - (3.0 + 0.5 - blocks.slack(p, 3.0))).abs() < 1e-6, "{along_x}");
        let s = 0.5f32.sqrt();
        let q = [-0.5, -0.9, -0.2];
        let diagonal = blocks.clear_until(q, [s, 0.0, s], 0.0);
        assert!((diagonal - (0.2 - blocks.slack(q, 0.0)) / s).abs() < 1e-6, "{diagonal}");
        // Backwards along x from the second block: its lower face is x = 0.
        let r = [0.25, 0.5, 0.5];
        let back = blocks.clear_until(r, [-1.0, 0.0, 0.0], 0.0);
        assert!((back - (0.25 - blocks.slack(r, 0.0))).abs() < 1e-6, "{back}");
        // In an occupied block the run ends at p's cell, x ∈ [-0.5, -0.375).
        let full = EmptyBlocks::new(unit_box(), 16, |_| true);
        let cell = full.clear_until(p, [1.0, 0.0, 0.0], 3.0);
        assert!((cell - (3.0 + 0.125 - full.slack(p, 3.0))).abs() < 1e-6, "{cell}");
        // Outside the box, or within the slack of the exit: no run.
        assert_eq!(blocks.clear_until([1.5, 0.0, 0.0], [1.0, 0.0, 0.0], 3.0), 3.0);
        assert_eq!(blocks.clear_until([-1e-6, 0.5, 0.5], [1.0, 0.0, 0.0], 3.0), 3.0);
        // The slack: a thousandth of a cell, and more far from the origin.
        assert!(blocks.slack([0.0; 3], 0.0) == MARGIN / 8.0);
        assert!(blocks.slack([100.0, 0.0, 0.0], 0.0) > 4.0 * blocks.slack([0.0; 3], 0.0));
    }
}
