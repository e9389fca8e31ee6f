//! The similarity transform `y ≈ s·R·x + t` that best maps one set of points onto another in
//! least squares (Horn 1987, "Closed-form solution of absolute orientation using unit
//! quaternions": the rotation is the eigenvector of the largest eigenvalue of a symmetric 4×4
//! matrix built from the cross-covariance; the scale is Umeyama's, `Σ yᵢ'·R xᵢ' / Σ |xᵢ'|²`
//! over the centred points). Structure from motion recovers a scene only up to such a
//! transform, so two sets of camera centres of one capture (COLMAP's, LLFF's, a refined set)
//! are compared after it; [`rotation_angle_deg`] then measures orientation errors.

use crate::formats::colmap::model::quaternion_to_matrix;

/// `y = scale · rotation · x + translation`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Similarity {
    pub scale: f64,
    /// Row-major.
    pub rotation: [[f64; 3]; 3],
    pub translation: [f64; 3],
}

impl Similarity {
    /// The transform applied to `x`.
    pub fn apply(&self, x: [f64; 3]) -> [f64; 3] {
        let r = mat_vec(self.rotation, x);
        std::array::from_fn(|i| self.scale * r[i] + self.translation[i])
    }
}

/// `m · v`.
pub fn mat_vec(m: [[f64; 3]; 3], v: [f64; 3]) -> [f64; 3] {
    std::array::from_fn(|i| m[i][0] * v[0] + m[i][1] * v[1] + m[i][2] * v[2])
}

/// The rotation by `angle` radians about unit `axis`, row-major (Rodrigues).
pub fn axis_angle(axis: [f64; 3], angle: f64) -> [[f64; 3]; 3] {
    let (s, c) = angle.sin_cos();
    let [x, y, z] = axis;
    let t = 1.0 - c;
    [
        [c + x * x * t, x * y * t - z * s, x * z * t + y * s],
        [y * x * t + z * s, c + y * y * t, y * z * t - x * s],
        [z * x * t - y * s, z * y * t + x * s, c + z * z * t],
    ]
}

/// `a · b`.
pub fn mat_mul(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| (0..3).map(|k| a[i][k] * b[k][j]).sum()))
}

/// `mᵀ`.
pub fn transpose(m: [[f64; 3]; 3]) -> [[f64; 3]; 3] {
    std::array::from_fn(|i| std::array::from_fn(|j| m[j][i]))
}

/// The angle of the rotation taking `a` to `b` (`b·aᵀ`), in degrees.
pub fn rotation_angle_deg(a: [[f64; 3]; 3], b: [[f64; 3]; 3]) -> f64 {
    let d = mat_mul(b, transpose(a));
    ((d[0][0] + d[1][1] + d[2][2] - 1.0) / 2.0).clamp(-1.0, 1.0).acos().to_degrees()
}

/// Eigenvalues and eigenvectors (columns of the second) of a symmetric 4×4 matrix by cyclic
/// Jacobi rotations.
fn jacobi4(mut a: [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0.0; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    for _ in 0..64 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j].powi(2))
            .sum();
        if off < 1e-30 {
            break;
        }
        for p in 0..4 {
            for q in p + 1..4 {
                if a[p][q].abs() < 1e-300 {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let t = if theta == 0.0 { 1.0 } else { t };
                let (c, s) = (1.0 / (t * t + 1.0).sqrt(), t / (t * t + 1.0).sqrt());
                for k in 0..4 {
                    let (akp, akq) = (a[k][p], a[k][q]);
                    a[k][p] = c * akp - s * akq;
                    a[k][q] = s * akp + c * akq;
                }
                for k in 0..4 {
                    let (apk, aqk) = (a[p][k], a[q][k]);
                    a[p][k] = c * apk - s * aqk;
                    a[q][k] = s * apk + c * aqk;
                }
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

/// The similarity that maps `from` onto `to` (same length, at least 3 points not all on one
/// line) in least squares; `None` when they are fewer, of different lengths, or degenerate.
pub fn align_points(from: &[[f64; 3]], to: &[[f64; 3]]) -> Option<Similarity> {
    if from.len() != to.len() || from.len() < 3 {
        return None;
    }
    let n = from.len() as f64;
    let mean = |p: &[[f64; 3]]| -> [f64; 3] { std::array::from_fn(|a| p.iter().map(|x| x[a]).sum::<f64>() / n) };
    let (mx, my) = (mean(from), mean(to));
    // S[a][b] = Σ x'_a y'_b.
    let mut s = [[0.0; 3]; 3];
    let mut xx = 0.0;
    for (x, y) in from.iter().zip(to) {
        let (xc, yc): ([f64; 3], [f64; 3]) =
            (std::array::from_fn(|a| x[a] - mx[a]), std::array::from_fn(|a| y[a] - my[a]));
        for a in 0..3 {
            for b in 0..3 {
                s[a][b] += xc[a] * yc[b];
            }
            xx += xc[a] * xc[a];
        }
    }
    if xx < 1e-300 {
        return None;
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let nmat = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (values, vectors) = jacobi4(nmat);
    let best = (0..4).max_by(|&i, &j| values[i].total_cmp(&values[j]))?;
    let q = [vectors[0][best], vectors[1][best], vectors[2][best], vectors[3][best]];
    let rotation = quaternion_to_matrix(q);
    // Degenerate (collinear) point sets leave the rotation about their line undetermined.
    let sorted = {
        let mut v = values;
        v.sort_by(f64::total_cmp);
        v
    };
    if (sorted[3] - sorted[2]).abs() < 1e-12 * sorted[3].abs().max(1e-300) {
        return None;
    }
    let mut xy = 0.0;
    for (x, y) in from.iter().zip(to) {
        let r = mat_vec(rotation, std::array::from_fn(|a| x[a] - mx[a]));
        xy += (0..3).map(|a| r[a] * (y[a] - my[a])).sum::<f64>();
    }
    let scale = xy / xx;
    let rm = mat_vec(rotation, mx);
    Some(Similarity { scale, rotation, translation: std::array::from_fn(|a| my[a] - scale * rm[a]) })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    #[test]
    fn a_known_similarity_is_recovered() {
        let mut rng = Rng::new(7, 0);
        let q = [0.3, -0.5, 0.7, 0.2];
        let truth = Similarity { scale: 2.5, rotation: quaternion_to_matrix(q), translation: [1.0, -3.0, 0.5] };
        let from: Vec<[f64; 3]> = (0..12).map(|_| std::array::from_fn(|_| rng.uniform() * 4.0 - 2.0)).collect();
        let to: Vec<[f64; 3]> = from.iter().map(|&x| truth.apply(x)).collect();
        let got = align_points(&from, &to).expect("aligned");
        assert!((got.scale - 2.5).abs() < 1e-9, "{}", got.scale);
        assert!(rotation_angle_deg(got.rotation, truth.rotation) < 1e-6);
        for a in 0..3 {
            assert!((got.translation[a] - truth.translation[a]).abs() < 1e-9);
        }
        // Collinear points, too few, or mismatched lengths: no transform.
        let line: Vec<[f64; 3]> = (0..5).map(|i| [f64::from(i), 0.0, 0.0]).collect();
        assert!(align_points(&line, &line).is_none());
        assert!(align_points(&from[..2], &to[..2]).is_none());
        assert!(align_points(&from, &to[..5]).is_none());
        // 90° about z.
        let rz = [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]];
        let id = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
        assert!((rotation_angle_deg(id, rz) - 90.0).abs() < 1e-9);
    }
}
