//! `--threshold auto`: half the median density at the training views' surface points.
//!
//! A mesh is one level set of σ, and σ has no natural unit: a trained field may peak at 50 or
//! at 5 000. What the renders do define is where the training rays stop: the points at their
//! expected depth (the point cloud, see `point_cloud`). Where the density rises steeply to a
//! surface, the level set through those points is near the level of their median density;
//! half of it puts the surface just in front of them, on the rising flank where the renders
//! start to become opaque, rather than in the middle of the surface's shell. On a field that
//! is a constant σ₀ inside a solid it gives σ₀/2, the solid's exact boundary.
//!
//! One level cannot fit parts of a scene that differ in density (the quickstart's spheres of
//! σ 8, 20 and 40 make a median of 20, whose half leaves out the σ 8 sphere): give
//! `--threshold` there.

use crate::export::probe::FieldProbe;

/// Half the median density at `points`, a point cloud's (`None` for no points).
pub fn auto_threshold(probe: &dyn FieldProbe, points: &[[f32; 3]]) -> Option<f32> {
    let flat: Vec<f32> = points.iter().flatten().copied().collect();
    let mut sigma: Vec<f32> = probe.density(&flat).into_iter().filter(|s| s.is_finite()).collect();
    if sigma.is_empty() {
        return None;
    }
    sigma.sort_by(f32::total_cmp);
    let n = sigma.len();
    let median = if n % 2 == 1 { sigma[n / 2] } else { 0.5 * (sigma[n / 2 - 1] + sigma[n / 2]) };
    Some(0.5 * median)
}
