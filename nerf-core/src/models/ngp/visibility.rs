//! Which occupancy cells the training cameras see (instant-ngp's `mark_untrained_density_grid`,
//! nerfacc's `OccGridEstimator.mark_invisible_cells`).
//!
//! A cell is seen when the sphere around it (its centre, radius half its diagonal, both in
//! the world: an unbounded model's cells are uncontracted, `contraction.rs`) reaches into some
//! training camera's image in front of the camera: the centre projects within the image grown
//! by what the sphere can add to it ([`sees`]), or the sphere reaches the camera's plane.
//! This is conservative: a cell partly in view counts as seen, and no training ray has a
//! sample in a cell marked unseen (tests/tests/ngp.rs marches the fox's training rays). A
//! cell that no camera sees gets no photo's constraint; the occupancy grid marks it unseen
//! (`occupancy_grid.rs`).

use nerf_data::Camera;
use rayon::prelude::*;

use crate::models::ngp::contraction::SceneContraction;
use crate::models::ngp::occupancy_grid::OccupancyGrid;

/// Whether each cell of `grid` (index order) is seen by one of `cameras` (see the module doc).
pub fn seen_cells(grid: &OccupancyGrid, contraction: Option<&SceneContraction>, cameras: &[Camera]) -> Vec<bool> {
    let size = grid.cell_size();
    let half_diagonal = 0.5 * (size[0] * size[0] + size[1] * size[1] + size[2] * size[2]).sqrt();
    (0..grid.cells())
        .into_par_iter()
        .map(|c| {
            let corner = grid.cell_corner(c);
            let centre: [f32; 3] = std::array::from_fn(|a| corner[a] + 0.5 * size[a]);
            let (world, radius) = match contraction {
                None => (centre, half_diagonal),
                Some(k) => {
                    // A contracted cell spans about ‖y‖∞² times its size in the world there.
                    let world = k.uncontract(centre);
                    (world, k.world_step(world, half_diagonal))
                }
            };
            cameras.iter().any(|cam| sees(cam, world, radius))
        })
        .collect()
}

/// Whether the sphere at `p` of radius `radius` may reach into `camera`'s image, in front of
/// it (conservative: true whenever it does). A point `δ` from the centre (`|δ| ≤ ρ`) at depth
/// `z > ρ` projects at most `f·ρ·(1 + |x/z| + |y/z|)/(z − ρ)` pixels from the centre's
/// projection. A sphere that reaches the camera's plane (`|z| ≤ ρ`) is seen when it comes
/// within `ρ + (z + ρ)·tan θ` of the optical axis, `θ` the half-angle of the image's diagonal
/// (the view's widest part in front of the sphere's nearest depth).
pub fn sees(camera: &Camera, p: [f32; 3], radius: f32) -> bool {
    let m = &camera.c2w;
    let q = [p[0] - m[0][3], p[1] - m[1][3], p[2] - m[2][3]];
    let depth = -(m[0][2] * q[0] + m[1][2] * q[1] + m[2][2] * q[2]);
    if depth < -radius {
        return false;
    }
    if depth <= radius {
        let along = q.iter().map(|v| v * v).sum::<f32>() - depth * depth;
        let (w, h) = (camera.width as f32, camera.height as f32);
        let tx = camera.cx.max(w - camera.cx) / camera.fx;
        let ty = camera.cy.max(h - camera.cy) / camera.fy;
        let reach = radius + (depth + radius) * (tx * tx + ty * ty).sqrt();
        return along.max(0.0).sqrt() <= reach;
    }
    let Some((u, v, _)) = camera.project(p) else { return false };
    let (nx, ny) = ((u - camera.cx) / camera.fx, (v - camera.cy) / camera.fy);
    let margin = camera.fx.max(camera.fy) * radius * (1.0 + nx.abs() + ny.abs()) / (depth - radius);
    let (w, h) = (camera.width as f32, camera.height as f32);
    u >= -margin && u <= w + margin && v >= -margin && v <= h + margin
}

#[cfg(test)]
mod tests {
    use super::*;
    use nerf_data::Aabb;
    use nerf_data::look_at;

    #[test]
    fn a_camera_sees_the_cells_in_its_frustum_and_not_those_behind_it() {
        // A 90° camera at z = 3 looking down −z at the origin over an 8³ grid of [−1, 1]³.
        let cam =
            Camera::from_fov(64, 64, std::f32::consts::FRAC_PI_2, look_at([0.0, 0.0, 3.0], [0.0; 3], [0.0, 1.0, 0.0]));
        let grid = OccupancyGrid::new(8, Aabb::cube(1.0), 1.0, 0.9);
        let seen = seen_cells(&grid, None, std::slice::from_ref(&cam));
        assert!(seen.iter().all(|s| *s), "the whole box is in a 90° view from 3 away");
        // Turned away, it sees none of it; sideways at x = 3 looking along +x, none either.
        let away = Camera::from_fov(64, 64, 0.5, look_at([0.0, 0.0, 3.0], [0.0, 0.0, 6.0], [0.0, 1.0, 0.0]));
        assert!(seen_cells(&grid, None, &[away]).iter().all(|s| !*s));
        // A narrow view (0.2 rad) sees a central column of cells, and the cells it sees are
        // those whose sphere meets the view cone.
        let narrow = Camera::from_fov(64, 64, 0.2, look_at([0.0, 0.0, 3.0], [0.0; 3], [0.0, 1.0, 0.0]));
        let seen = seen_cells(&grid, None, std::slice::from_ref(&narrow));
        let count = seen.iter().filter(|s| **s).count();
        assert!(count > 0 && count < 512 / 2, "{count}");
        let mut far_out = seen.iter().enumerate().filter(|(c, _)| {
            let corner = grid.cell_corner(*c);
            (corner[0] + 0.125).hypot(corner[1] + 0.125) > 1.2
        });
        assert!(far_out.clone().count() > 0 && far_out.all(|(_, s)| !s), "the box's corner columns are unseen");
        for (c, s) in seen.iter().enumerate() {
            let corner = grid.cell_corner(c);
            let centre: [f32; 3] = std::array::from_fn(|a| corner[a] + 0.125);
            let r = (centre[0] * centre[0] + centre[1] * centre[1]).sqrt();
            // The cone's half-angle is 0.1 rad: it reaches radius (3 − z)·tan 0.1 at depth 3 − z.
            let reach = (3.0 - centre[2]) * 0.1f32.tan();
            let sphere = 0.125 * 3f32.sqrt();
            // The test is conservative by up to the sphere's projected size (`sees`).
            if r > 1.5 * reach + 3.0 * sphere {
                assert!(!s, "cell {c} at {centre:?} is outside the cone");
            }
            if r < reach {
                assert!(s, "cell {c} at {centre:?} is inside the cone");
            }
        }
    }

    #[test]
    fn contracted_cells_are_seen_where_their_world_points_are() {
        // Outer box [−2, 2]³ on a 64³ grid: the far shell behind a camera at the origin looking
        // along +x is unseen, the shell in front of it seen.
        let outer = Aabb::cube(2.0);
        let k = SceneContraction::new(&outer);
        let grid = OccupancyGrid::new(64, outer, 1.0, 0.9);
        let cam = Camera::from_fov(32, 32, 0.6, look_at([0.0; 3], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]));
        let seen = seen_cells(&grid, Some(&k), std::slice::from_ref(&cam));
        let at = |p: [f32; 3]| seen[grid.cell_of(p).expect("inside")];
        assert!(at([1.8, 0.0, 0.0]) && at([1.2, 0.05, -0.05]), "ahead, in the shell");
        assert!(!at([-1.8, 0.0, 0.0]) && !at([0.0, 1.8, 0.0]), "behind and beside");
    }
}
