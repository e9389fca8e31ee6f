//! One Adam step (Kingma & Ba 2015, Algorithm 1) fused into a single pass over a parameter,
//! its gradient and its two moments, in Burn's formulation and order of operations
//! (`burn::optim::Adam`, its oracle):
//!
//! ```text
//! m ← β₁·m + (1 − β₁)·g          v ← β₂·v + (1 − β₂)·g²
//! θ ← θ − lr · (m · √(1 − β₂ᵗ)/(1 − β₁ᵗ)) / (√v + ε·√(1 − β₂ᵗ))
//! ```
//!
//! Burn's Adam runs this as thirteen tensor ops, each a pass over the parameter that allocates
//! its result; on the CPU backends they run on one thread, and for the instant-ngp table
//! (1.4 M values) they were a fifth of a step. tiny-cuda-nn fuses it the same way.
//!
//! | backend | implementation |
//! |---|---|
//! | `Flex` | one multithreaded pass, in place on the parameter and moments when unshared |
//! | `NdArray`, `Cube` (wgpu, CUDA) | the backend's own elementwise ops, in Burn's order |
//! | `Autodiff` | the inner backend's (an optimiser step is never differentiated) |
//!
//! **Lazy** steps ([`AdamStep::lazy`]) leave every value whose gradient is exactly `0` as it
//! is: its parameter value and both moments keep their values (neither decays), and the bias
//! corrections use the optimiser's one step count `t`. Where every gradient value is non-zero a
//! lazy step is the dense step bit for bit. This is tiny-cuda-nn's rule for the hash encoding's
//! parameters (instant-ngp: a hash row no sample of the batch touched gets a zero gradient and
//! is skipped) and TensorFlow's `LazyAdam`; on the CPU it turns the untouched rows' seven
//! memory passes into one read of the gradient.

// `NdArray` is deprecated upstream but still one of the project's backends; the macro's
// generated dispatch names it outside any item an attribute could cover.
#![allow(deprecated)]

use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, TensorMetadata, backend_extension};
use burn::prelude::*;
use burn::tensor::{DType, Scalar};
use rayon::prelude::*;

use crate::kernels::host::{flex_f32, read_f32};

/// Values per task of the host pass.
const VALUES_PER_TASK: usize = 1 << 15;

/// One step's hyperparameters: the learning rate, Adam's `β₁`, `β₂`, `ε`, and the step number
/// `t` (1 for the first step).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdamStep {
    pub lr: f32,
    pub beta_1: f32,
    pub beta_2: f32,
    pub epsilon: f32,
    pub time: usize,
    /// Skip every value whose gradient is exactly 0 (see the module doc).
    pub lazy: bool,
}

impl AdamStep {
    /// The bias corrections as Burn computes them (in `f32`): the factor on `m`,
    /// `√(1 − β₂ᵗ)/(1 − β₁ᵗ)`, and the `ε` added to `√v`, `ε·√(1 − β₂ᵗ)`.
    pub fn corrections(&self) -> (f32, f32) {
        let time = i32::try_from(self.time).unwrap_or(i32::MAX);
        let bias_correction_2 = (1.0 - self.beta_2.powi(time)).sqrt();
        (bias_correction_2 / (1.0 - self.beta_1.powi(time)), self.epsilon * bias_correction_2)
    }
}

/// The fused Adam step as a backend extension.
#[backend_extension(Flex, NdArray, Cube, Autodiff, Fusion: cfg(feature = "fusion"))]
pub trait AdamOps: Backend {
    /// The parameter, the first and the second moment after one step with gradient `grad`
    /// (all four of one shape).
    #[fusion(meta = |param, _grad, moment_1, moment_2, _step| (param.clone(), moment_1.clone(), moment_2.clone()))]
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        step: AdamStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>);
}

/// One Adam step on `param` (see the module doc): returns the parameter, `m` and `v` after it.
/// The tensors must share one shape and, on an autodiff device, be the inner (untracked)
/// tensors, as an optimiser holds them.
pub fn adam_step<const D: usize>(
    param: Tensor<D>,
    grad: Tensor<D>,
    moment_1: Tensor<D>,
    moment_2: Tensor<D>,
    step: AdamStep,
) -> (Tensor<D>, Tensor<D>, Tensor<D>) {
    let (p, m, v) = Dispatch::adam_step(
        param.into_dispatch(),
        grad.into_dispatch(),
        moment_1.into_dispatch(),
        moment_2.into_dispatch(),
        step,
    );
    (Tensor::from_dispatch(p), Tensor::from_dispatch(m), Tensor::from_dispatch(v))
}

/// The step on the host, in place: `param`, `m`, `v` are overwritten, `grad` is read (all of
/// one length). Each value's arithmetic is Burn's, in Burn's order.
pub fn adam_host(param: &mut [f32], grad: &[f32], moment_1: &mut [f32], moment_2: &mut [f32], step: &AdamStep) {
    assert!(
        param.len() == grad.len() && grad.len() == moment_1.len() && grad.len() == moment_2.len(),
        "Adam: the parameter, gradient and moments differ in length"
    );
    let (b1, b2, lr) = (step.beta_1, step.beta_2, step.lr);
    let (c1, c2) = (1.0 - b1, 1.0 - b2);
    let (factor, epsilon) = step.corrections();
    let chunks = param
        .par_chunks_mut(VALUES_PER_TASK)
        .zip(grad.par_chunks(VALUES_PER_TASK))
        .zip(moment_1.par_chunks_mut(VALUES_PER_TASK))
        .zip(moment_2.par_chunks_mut(VALUES_PER_TASK));
    let lazy = step.lazy;
    chunks.for_each(|(((p, g), m), v)| {
        for (((p, g), m), v) in p.iter_mut().zip(g).zip(m.iter_mut()).zip(v.iter_mut()) {
            if lazy && *g == 0.0 {
                continue;
            }
            *m = *m * b1 + *g * c1;
            *v = *v * b2 + (*g * *g) * c2;
            let update = (*m * factor) / (v.sqrt() + epsilon);
            *p -= update * lr;
        }
    });
}

/// Burn's sequence of elementwise ops on any backend (what the `NdArray` and `Cube` backends
/// run, and the flex fallback for tensors it cannot read in place); a lazy step keeps the old
/// values where the gradient is 0.
fn composed<B: Backend>(
    param: FloatTensor<B>,
    grad: FloatTensor<B>,
    moment_1: FloatTensor<B>,
    moment_2: FloatTensor<B>,
    step: AdamStep,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    if !step.lazy {
        return composed_dense::<B>(param, grad, moment_1, moment_2, step);
    }
    let bool_dtype = burn::backend::get_device_settings::<B>(&grad.device()).bool_dtype;
    let untouched = B::float_equal_elem(grad.clone(), Scalar::from(0.0f32), bool_dtype);
    let (old_p, old_m, old_v) = (param.clone(), moment_1.clone(), moment_2.clone());
    let (p, m, v) = composed_dense::<B>(param, grad, moment_1, moment_2, step);
    (
        B::float_mask_where(p, untouched.clone(), old_p),
        B::float_mask_where(m, untouched.clone(), old_m),
        B::float_mask_where(v, untouched, old_v),
    )
}

/// The dense step as Burn's ops.
fn composed_dense<B: Backend>(
    param: FloatTensor<B>,
    grad: FloatTensor<B>,
    moment_1: FloatTensor<B>,
    moment_2: FloatTensor<B>,
    step: AdamStep,
) -> (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>) {
    let s = |x: f32| Scalar::from(x);
    let (factor, epsilon) = step.corrections();
    let m = B::float_add(
        B::float_mul_scalar(moment_1, s(step.beta_1)),
        B::float_mul_scalar(grad.clone(), s(1.0 - step.beta_1)),
    );
    let g2 = B::float_mul(grad.clone(), grad);
    let v = B::float_add(B::float_mul_scalar(moment_2, s(step.beta_2)), B::float_mul_scalar(g2, s(1.0 - step.beta_2)));
    let update = B::float_div(
        B::float_mul_scalar(m.clone(), s(factor)),
        B::float_add_scalar(B::float_sqrt(v.clone()), s(epsilon)),
    );
    (B::float_sub(param, B::float_mul_scalar(update, s(step.lr))), m, v)
}

/// `tensor` itself when this op may overwrite it in place (unshared, contiguous `f32`s that are
/// all of its storage), else a fresh contiguous copy of its values.
fn exclusive(mut tensor: FlexTensor) -> FlexTensor {
    let n = tensor.shape().num_elements();
    let whole = tensor.dtype() == DType::F32 && tensor.layout().contiguous_offsets() == Some((0, n));
    if whole && tensor.try_storage_mut::<f32>().is_some_and(|values| values.len() == n) {
        return tensor;
    }
    let shape = tensor.shape();
    FlexTensor::from_data(TensorData::new(read_f32::<burn::backend::Flex>(tensor), shape))
}

impl AdamOps for burn::backend::Flex {
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        step: AdamStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let n = grad.shape().num_elements();
        // The host pass for `f32`s of one size only (a copy in `exclusive` must not change a
        // tensor's dtype); anything else goes to the composed ops.
        let same =
            [&param, &moment_1, &moment_2].iter().all(|t| t.shape().num_elements() == n && t.dtype() == DType::F32);
        let Some(g) = flex_f32(&grad).filter(|_| same) else {
            return composed::<Self>(param, grad, moment_1, moment_2, step);
        };
        let (mut p, mut m, mut v) = (exclusive(param), exclusive(moment_1), exclusive(moment_2));
        match (p.try_storage_mut::<f32>(), m.try_storage_mut::<f32>(), v.try_storage_mut::<f32>()) {
            (Some(pv), Some(mv), Some(vv)) => adam_host(pv, g, mv, vv, &step),
            _ => unreachable!("exclusive returns unshared f32 tensors"),
        }
        (p, m, v)
    }
}

macro_rules! composed_adam {
    ($($backend:ty),*) => {$(
        impl AdamOps for $backend {
            fn adam_step(
                param: FloatTensor<Self>,
                grad: FloatTensor<Self>,
                moment_1: FloatTensor<Self>,
                moment_2: FloatTensor<Self>,
                step: AdamStep,
            ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
                composed::<Self>(param, grad, moment_1, moment_2, step)
            }
        }
    )*};
}

composed_adam!(burn::backend::NdArray, burn_cubecl::CubeBackend);

impl<B: AdamOps, C: burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy> AdamOps for Autodiff<B, C> {
    fn adam_step(
        param: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        moment_1: FloatTensor<Self>,
        moment_2: FloatTensor<Self>,
        step: AdamStep,
    ) -> (FloatTensor<Self>, FloatTensor<Self>, FloatTensor<Self>) {
        let inner = <Self as AutodiffBackend>::inner;
        let (p, m, v) = B::adam_step(inner(param), inner(grad), inner(moment_1), inner(moment_2), step);
        let outer = <Self as AutodiffBackend>::from_inner;
        (outer(p), outer(m), outer(v))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The host step against its definition in `f64` for a few values, and the first step's
    /// closed form: from zero moments, `θ − lr · g/(|g| + ε)` (each update is `lr` in size).
    #[test]
    fn the_host_step_is_adam() {
        let step = AdamStep { lr: 0.01, beta_1: 0.9, beta_2: 0.99, epsilon: 1e-8, time: 1, lazy: false };
        let grad = [0.5f32, -2.0, 1e-3, 0.0];
        let mut p = [1.0f32, 2.0, 3.0, 4.0];
        let (mut m, mut v) = ([0.0f32; 4], [0.0f32; 4]);
        adam_host(&mut p, &grad, &mut m, &mut v, &step);
        for i in 0..4 {
            let g = f64::from(grad[i]);
            let expected = [1.0, 2.0, 3.0, 4.0][i] - 0.01 * g / (g.abs() + 1e-8);
            assert!((f64::from(p[i]) - expected).abs() < 1e-6, "value {i}: {} against {expected}", p[i]);
        }
        // A second step, against the recurrences in f64.
        let step = AdamStep { time: 2, ..step };
        let grad2 = [0.25f32, 1.0, -1e-3, 2.0];
        let before = p;
        adam_host(&mut p, &grad2, &mut m, &mut v, &step);
        for i in 0..4 {
            let (g1, g2) = (f64::from(grad[i]), f64::from(grad2[i]));
            let m2 = 0.9 * (0.1 * g1) + 0.1 * g2;
            let v2 = 0.99 * (0.01 * g1 * g1) + 0.01 * g2 * g2;
            let (c1, c2) = (1.0 - 0.9f64.powi(2), 1.0 - 0.99f64.powi(2));
            let expected = f64::from(before[i]) - 0.01 * (m2 / c1) / ((v2 / c2).sqrt() + 1e-8);
            assert!((f64::from(p[i]) - expected).abs() < 1e-6, "value {i}: {} against {expected}", p[i]);
            assert!((f64::from(m[i]) - m2).abs() < 1e-7 && (f64::from(v[i]) - v2).abs() < 1e-7);
        }
    }
}
