//! The sampling lattice of a mesh export: cubic cells over a box, `resolution` of them along
//! its longest side (the lattice may overhang the box's shorter sides by under a cell).

use nerf_data::Aabb;

use crate::export::error::ExportError;

/// Lattice points `origin + (i, j, k) · cell` for `i ≤ cells[0]`, `j ≤ cells[1]`, `k ≤ cells[2]`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Lattice {
    pub origin: [f32; 3],
    pub cell: f32,
    pub cells: [usize; 3],
}

/// The finest lattice an export accepts along the longest side (so that lattice point ids fit
/// in 32 bits).
pub const MAX_RESOLUTION: usize = 1024;

impl Lattice {
    /// `resolution` cells along the longest side of `b` (8 ..= [`MAX_RESOLUTION`]).
    pub fn over(b: Aabb, resolution: usize) -> Result<Self, ExportError> {
        if !(8..=MAX_RESOLUTION).contains(&resolution) {
            return Err(ExportError::Resolution(resolution));
        }
        let extent = [0, 1, 2].map(|k| b.max[k] - b.min[k]);
        let longest = extent.iter().copied().fold(0.0f32, f32::max);
        if !(extent.iter().all(|e| e.is_finite() && *e > 0.0)) {
            return Err(ExportError::EmptyBox { min: b.min, max: b.max });
        }
        let cell = longest / resolution as f32;
        let cells = extent.map(|e| ((e / cell - 1e-4).ceil() as usize).clamp(1, resolution));
        Ok(Self { origin: b.min, cell, cells })
    }

    /// Lattice points per axis.
    pub fn points(&self) -> [usize; 3] {
        self.cells.map(|c| c + 1)
    }

    /// The lattice point `(i, j, k)`.
    pub fn point(&self, i: usize, j: usize, k: usize) -> [f32; 3] {
        [
            self.origin[0] + i as f32 * self.cell,
            self.origin[1] + j as f32 * self.cell,
            self.origin[2] + k as f32 * self.cell,
        ]
    }

    /// `"nx×ny×nz"` cells, for messages.
    pub fn describe(&self) -> String {
        format!("{}×{}×{}", self.cells[0], self.cells[1], self.cells[2])
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_are_cubic_and_cover_the_box() {
        let b = Aabb { min: [-1.0, -0.5, 0.0], max: [1.0, 0.5, 0.3] };
        let l = Lattice::over(b, 20).expect("lattice");
        assert!((l.cell - 0.1).abs() < 1e-7);
        assert_eq!(l.cells, [20, 10, 3]);
        let far = l.point(20, 10, 3);
        assert!(far[0] >= 1.0 - 1e-6 && far[1] >= 0.5 - 1e-6 && far[2] >= 0.3 - 1e-6, "{far:?}");
        assert!(matches!(Lattice::over(b, 4), Err(ExportError::Resolution(4))));
        assert!(matches!(Lattice::over(Aabb::cube(0.0), 16), Err(ExportError::EmptyBox { .. })));
    }
}
