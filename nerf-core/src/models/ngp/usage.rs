//! How much of the occupancy grid and the hash table (when the field has one) a trained
//! scene uses.

use serde::{Deserialize, Serialize};

use crate::models::ngp::model::{DENSITY_CHUNK, NgpModel};

/// How much of the grid and the hash table the scene uses (reported at the end of a fit).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct NgpUsage {
    pub grid_cells: usize,
    pub occupied_cells: usize,
    /// Cells no training camera sees (`model.ngp.cull_unseen`).
    #[serde(default)]
    pub unseen_cells: usize,
    /// Rows per level (empty when the field's encoding is not a hash grid).
    pub table_rows: Vec<usize>,
    /// Rows per level touched by points in occupied cells (empty likewise).
    pub used_rows: Vec<usize>,
}

impl NgpModel {
    /// Grid cells and table rows the scene uses: rows touched by a lattice of points (spaced
    /// like the finest level, at most 4³ per cell) in every occupied cell.
    pub fn usage(&self) -> NgpUsage {
        let Some(enc) = self.field.position_encoding.hash() else {
            let cells = (self.grid.cells(), self.grid.occupied_cells());
            return NgpUsage {
                grid_cells: cells.0,
                occupied_cells: cells.1,
                unseen_cells: self.grid.unseen_cells(),
                table_rows: vec![],
                used_rows: vec![],
            };
        };
        let layout = enc.level_layout();
        let finest = layout.last().map_or(1, |l| l.resolution);
        let sub = (finest / self.grid.resolution).clamp(1, 4);
        let size = self.grid.cell_size();
        let total: usize = layout.iter().map(|l| l.rows).sum();
        let mut touched = vec![false; total];
        let mut points = Vec::new();
        for c in (0..self.grid.cells()).filter(|c| self.grid.occupied()[*c]) {
            let corner = self.grid.cell_corner(c);
            for k in 0..sub * sub * sub {
                let f = [k % sub, (k / sub) % sub, k / (sub * sub)];
                for a in 0..3 {
                    points.push(corner[a] + (f[a] as f32 + 0.5) / sub as f32 * size[a]);
                }
            }
            if points.len() >= 3 * DENSITY_CHUNK {
                enc.lookup(&points).rows.iter().for_each(|r| touched[*r as usize] = true);
                points.clear();
            }
        }
        enc.lookup(&points).rows.iter().for_each(|r| touched[*r as usize] = true);
        NgpUsage {
            grid_cells: self.grid.cells(),
            occupied_cells: self.grid.occupied_cells(),
            unseen_cells: self.grid.unseen_cells(),
            table_rows: layout.iter().map(|l| l.rows).collect(),
            used_rows: enc.used_rows(&touched),
        }
    }
}
