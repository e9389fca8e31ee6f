//! Real spherical harmonics up to degree 3 (16 functions) of a unit direction: the view-direction
//! encoding of instant-ngp. Orthonormal on the sphere: `∫ Yᵢ Yⱼ dω = δᵢⱼ` (pinned by a test).
//! Directions never need gradients, so the basis is evaluated on the CPU.

/// Number of basis functions (degrees 0..=3).
pub const SH_COEFFICIENTS: usize = 16;

/// The 16 real SH basis values of the unit direction `(x, y, z)`.
pub fn spherical_harmonics(d: [f32; 3]) -> [f32; SH_COEFFICIENTS] {
    let [x, y, z] = d;
    let (xx, yy, zz) = (x * x, y * y, z * z);
    [
        0.282_094_8,
        -0.488_602_5 * y,
        0.488_602_5 * z,
        -0.488_602_5 * x,
        1.092_548_4 * x * y,
        -1.092_548_4 * y * z,
        0.315_391_57 * (2.0 * zz - xx - yy),
        -1.092_548_4 * x * z,
        0.546_274_2 * (xx - yy),
        -0.590_043_6 * y * (3.0 * xx - yy),
        2.890_611_4 * x * y * z,
        -0.457_045_8 * y * (4.0 * zz - xx - yy),
        0.373_176_33 * z * (2.0 * zz - 3.0 * xx - 3.0 * yy),
        -0.457_045_8 * x * (4.0 * zz - xx - yy),
        1.445_305_7 * z * (xx - yy),
        -0.590_043_6 * x * (xx - 3.0 * yy),
    ]
}

/// The basis of `n` directions `[n · 3]` (normalised here), row-major `[n, 16]`.
pub fn spherical_harmonics_rows(directions: &[f32]) -> Vec<f32> {
    let mut out = Vec::with_capacity(directions.len() / 3 * SH_COEFFICIENTS);
    for d in directions.chunks_exact(3) {
        let n = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-12);
        out.extend_from_slice(&spherical_harmonics([d[0] / n, d[1] / n, d[2] / n]));
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_basis_is_orthonormal_on_the_sphere() {
        // Quadrature: a Fibonacci lattice of n points, each of weight 4π/n.
        let n = 20_000;
        let golden = std::f64::consts::PI * (3.0 - 5f64.sqrt());
        let mut gram = [[0f64; SH_COEFFICIENTS]; SH_COEFFICIENTS];
        for k in 0..n {
            let z = 1.0 - 2.0 * (k as f64 + 0.5) / n as f64;
            let r = (1.0 - z * z).sqrt();
            let phi = golden * k as f64;
            let y = spherical_harmonics([(r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32]);
            for i in 0..SH_COEFFICIENTS {
                for j in 0..SH_COEFFICIENTS {
                    gram[i][j] += f64::from(y[i]) * f64::from(y[j]) * 4.0 * std::f64::consts::PI / n as f64;
                }
            }
        }
        for (i, row) in gram.iter().enumerate() {
            for (j, g) in row.iter().enumerate() {
                let want = if i == j { 1.0 } else { 0.0 };
                assert!((g - want).abs() < 2e-3, "⟨Y{i}, Y{j}⟩ = {g}");
            }
        }
    }
}
