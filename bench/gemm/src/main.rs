//! Times the `gemm` crate on the products of one lego-cpu layer (1 024 rays × 48 samples =
//! 49 152 rows, 64 units): forward `x·W`, backward `g·Wᵀ` and `xᵀ·g`, plus the skip layer's and
//! the colour head's shapes; on one thread and on rayon's pool. Prints ms and GFLOP/s.

use std::time::Instant;

/// `C [m, n] = A [m, k] · B [k, n]`; `a_t` / `b_t`: the operand is stored transposed.
fn time(m: usize, k: usize, n: usize, a_t: bool, b_t: bool, par: gemm::Parallelism, label: &str) {
    let a = vec![0.5f32; m * k];
    let b = vec![0.25f32; k * n];
    let mut c = vec![0f32; m * n];
    let (a_rs, a_cs) = if a_t { (1, m as isize) } else { (k as isize, 1) };
    let (b_rs, b_cs) = if b_t { (1, k as isize) } else { (n as isize, 1) };
    let reps = 20;
    let start = Instant::now();
    for _ in 0..reps {
        // SAFETY: every index the strides reach lies inside `a`, `b` and `c`, which do not overlap.
        unsafe {
            gemm::gemm(
                m, n, k, c.as_mut_ptr(), 1, n as isize, false, a.as_ptr(), a_cs, a_rs, b.as_ptr(), b_cs, b_rs, 0.0,
                1.0, false, false, false, par,
            );
        }
    }
    let s = start.elapsed().as_secs_f64() / f64::from(reps);
    println!("{label:34} {:8.3} ms {:7.1} GFLOP/s", s * 1e3, 2.0 * (m * n * k) as f64 / s / 1e9);
}

fn main() {
    let rows = 49_152;
    println!("gemm kernels: {}", if cfg!(feature = "v4") { "x86-v4 (AVX-512 where the CPU has it)" } else { "FMA" });
    for (par, name) in [(gemm::Parallelism::None, "1 thread"), (gemm::Parallelism::Rayon(0), "rayon")] {
        time(rows, 64, 64, false, false, par, &format!("{name}: x·W [N,64]·[64,64]"));
        time(rows, 64, 64, false, true, par, &format!("{name}: g·Wᵀ"));
        time(64, rows, 64, true, false, par, &format!("{name}: xᵀ·g [64,N]·[N,64]"));
        time(rows, 127, 64, false, false, par, &format!("{name}: skip [N,127]·[127,64]"));
        time(127, rows, 64, true, false, par, &format!("{name}: skip xᵀ·g"));
        time(rows, 91, 32, false, false, par, &format!("{name}: colour [N,91]·[91,32]"));
    }
}
