//! 3-vector helpers shared by the cameras, the loaders and the render paths.

use std::ops::{Add, Mul, Sub};

/// A float that has a square root (`f32`, `f64`).
pub trait Real: Copy + Add<Output = Self> + Sub<Output = Self> + Mul<Output = Self> + PartialOrd {
    fn sqrt(self) -> Self;
    /// The smallest length [`normalize`] divides by.
    const TINY: Self;
}

impl Real for f32 {
    fn sqrt(self) -> Self {
        f32::sqrt(self)
    }
    const TINY: Self = 1e-12;
}

impl Real for f64 {
    fn sqrt(self) -> Self {
        f64::sqrt(self)
    }
    const TINY: Self = 1e-12;
}

/// `a · b`.
pub fn dot<T: Real>(a: [T; 3], b: [T; 3]) -> T {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// `a × b`.
pub fn cross<T: Real>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]
}

/// `a − b`.
pub fn sub<T: Real>(a: [T; 3], b: [T; 3]) -> [T; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// `|a|`.
pub fn length<T: Real>(a: [T; 3]) -> T {
    dot(a, a).sqrt()
}

/// `a / max(|a|, 1e-12)`.
pub fn normalize<T: Real + std::ops::Div<Output = T>>(a: [T; 3]) -> [T; 3] {
    let n = length(a);
    let n = if n > T::TINY { n } else { T::TINY };
    a.map(|x| x / n)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn right_handed_and_unit() {
        assert_eq!(cross([1.0f32, 0.0, 0.0], [0.0, 1.0, 0.0]), [0.0, 0.0, 1.0]);
        assert_eq!(dot([1.0f64, 2.0, 3.0], [4.0, 5.0, 6.0]), 32.0);
        let n = normalize([3.0f64, 0.0, 4.0]);
        assert_eq!(n, [0.6, 0.0, 0.8]);
        assert_eq!(normalize([0.0f32; 3]), [0.0; 3]);
        assert_eq!(sub([1.0f32, 2.0, 3.0], [1.0, 1.0, 1.0]), [0.0, 1.0, 2.0]);
    }
}
