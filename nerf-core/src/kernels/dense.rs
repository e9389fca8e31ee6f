//! A fully connected layer, `y = act(x·W + b)`, as one op: the product, the bias and a ReLU in
//! one pass over the output, and a hand-written backward (tiny-cuda-nn fuses whole MLPs the same
//! way on the GPU; Müller et al. 2021, "Real-time neural radiance caching for path tracing").
//!
//! Burn's `Linear` is a `matmul` followed by a broadcast add, and the activation a third op; each
//! makes a full pass over the `[N, out]` output, keeps its own autodiff node, and has a backward
//! of its own (a mask pass, a column sum, two products). On Burn's `flex` backend every product's
//! output buffer is also allocated as bytes and then copied once more to align it (burn-flex's
//! `FlexTensor::empty`): 12 % of a lego-cpu step, measured with `perf` on 2026-12-20.
//!
//! Forward: `y = act(x·W + b)` with `W` `[in, out]` (Burn's `Linear` layout), `act` ReLU or the
//! identity ([`DenseActivation`]). Backward, from `g = ∂L/∂y`:
//! - `g_z = g ⊙ [y > 0]` for ReLU (`g` itself otherwise): [`DenseOps::dense_activation_backward`];
//! - `∂L/∂W = xᵀ·g_z`, `∂L/∂b = Σ_rows g_z`: [`DenseOps::dense_weight_grad`];
//! - `∂L/∂x = g_z·Wᵀ`, only when `x` has a gradient (a network's input usually does not):
//!   [`DenseOps::dense_input_grad`].
//!
//! | backend | implementation |
//! |---|---|
//! | `Flex` | the `gemm` crate (what Burn's flex matmul calls) on the tensors' memory in place |
//! | `NdArray`, `Cube` (wgpu, CUDA) | the backend's own `matmul`, add and `relu`, under one autodiff node |
//! | `Autodiff` | the backward above, through the inner backend's three backward ops |
//!
//! On flex the rows go in blocks of [`ROWS_PER_TASK`] across threads: each block's bias, product
//! and ReLU while it is in cache; `∂L/∂W` is per-block products summed in block order, so the
//! result does not depend on the thread count. On a GPU the product is cubecl's autotuned matmul.
//!
//! `Mlp` (`field/mlp.rs`) uses it for every layer whose activation is ReLU or none, unless its
//! `kernels` is `"tensor"` (Burn's `Linear` and activations: the oracle the tests compare with).

// `NdArray` is deprecated upstream but still one of the project's backends; the macro's
// generated dispatch names it outside any item an attribute could cover.
#![allow(deprecated)]

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, TensorMetadata, backend_extension};
use burn::prelude::*;
use burn::tensor::DType;
use rayon::prelude::*;

use crate::kernels::host::{dims2, flex_f32, par_zeros};

/// Rows per task on the CPU: a block's input and output (`64` columns: 512 KiB together) stay in
/// a core's L2 cache between the product and the activation. The blocks are fixed, not sized to
/// the thread count, so that `∂L/∂W`'s per-block sums add up the same way on every machine.
pub const ROWS_PER_TASK: usize = 1024;

/// The activation fused into a dense layer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum DenseActivation {
    /// `y = x·W + b`.
    None,
    /// `y = max(0, x·W + b)`.
    Relu,
}

/// The fused dense layer as a backend extension.
#[backend_extension(Flex, NdArray, Cube, Autodiff, Fusion: cfg(feature = "fusion"))]
pub trait DenseOps: Backend {
    /// `x` `[N, in]`, `weight` `[in, out]`, `bias` `[out]` → `act(x·W + b)` `[N, out]`.
    #[fusion(dtype = x, shape = Shape::new([x[0], weight[1]]))]
    fn dense(
        x: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        activation: DenseActivation,
    ) -> FloatTensor<Self>;

    /// The pre-activation gradient `[N, out]` from the layer's output `y` and its gradient.
    #[fusion(dtype = grad, shape = grad)]
    fn dense_activation_backward(
        y: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        activation: DenseActivation,
    ) -> FloatTensor<Self>;

    /// `∂L/∂W = xᵀ·g_z` `[in, out]` and `∂L/∂b = Σ_rows g_z` `[out]`.
    #[fusion(meta = weight_grad_meta)]
    fn dense_weight_grad(x: FloatTensor<Self>, grad_z: FloatTensor<Self>) -> (FloatTensor<Self>, FloatTensor<Self>);

    /// `∂L/∂x = g_z·Wᵀ` `[N, in]`.
    #[fusion(dtype = grad_z, shape = Shape::new([grad_z[0], weight[0]]))]
    fn dense_input_grad(grad_z: FloatTensor<Self>, weight: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// Under Burn's fusion, [`DenseOps::dense_weight_grad`]'s outputs as the stream records them.
#[cfg(feature = "fusion")]
fn weight_grad_meta(
    x: &burn::backend::fusion::custom::TensorSpec,
    grad_z: &burn::backend::fusion::custom::TensorSpec,
) -> (burn::backend::fusion::custom::TensorSpec, burn::backend::fusion::custom::TensorSpec) {
    use burn::backend::fusion::custom::TensorSpec;
    let (input, out) = (x.shape[1], grad_z.shape[1]);
    (TensorSpec::new(Shape::new([input, out]), x.dtype), TensorSpec::new(Shape::new([out]), x.dtype))
}

/// `act(x·W + b)` (see the module doc); differentiable in all three on an autodiff device.
///
/// # Shapes
/// - `x`: `[N, in]`, `weight`: `[in, out]`, `bias`: `[out]` → `[N, out]`
pub fn dense(x: Tensor<2>, weight: Tensor<2>, bias: Tensor<1>, activation: DenseActivation) -> Tensor<2> {
    Tensor::from_dispatch(Dispatch::dense(x.into_dispatch(), weight.into_dispatch(), bias.into_dispatch(), activation))
}

/// A matrix read through its strides: element `(i, j)` at `values[i·rs + j·cs]` (`rs` between
/// rows, `cs` between columns), so that a transpose is a view, not a copy.
#[derive(Debug, Clone, Copy)]
struct View<'a> {
    values: &'a [f32],
    rs: usize,
    cs: usize,
}

impl View<'_> {
    /// Whether every element of a `rows × cols` view lies inside `values`.
    fn covers(&self, rows: usize, cols: usize) -> bool {
        rows == 0 || cols == 0 || (rows - 1) * self.rs + (cols - 1) * self.cs < self.values.len()
    }
}

/// `out = (accumulate ? out : 0) + a·b`, `out` row-major `[m, n]`, single-threaded.
///
/// # Panics
/// When a view does not hold its matrix (the bounds the `gemm` call relies on).
#[allow(unsafe_code)]
fn matmul_into(out: &mut [f32], m: usize, n: usize, k: usize, a: View<'_>, b: View<'_>, accumulate: bool) {
    assert!(out.len() >= m * n && a.covers(m, k) && b.covers(k, n), "matmul_into: a view is out of bounds");
    if m == 0 || n == 0 {
        return;
    }
    let stride = |s: usize| isize::try_from(s).expect("a stride that fits isize");
    // SAFETY: the assertion above keeps every element `gemm` reads (`a`: row i < m, column
    // j < k at `i·rs + j·cs`; `b` likewise) and writes (`out`: `i·n + j`) inside its slice; the
    // slices do not overlap (`out` is borrowed mutably).
    unsafe {
        gemm::gemm(
            m,
            n,
            k,
            out.as_mut_ptr(),
            1,
            stride(n),
            accumulate,
            a.values.as_ptr(),
            stride(a.cs),
            stride(a.rs),
            b.values.as_ptr(),
            stride(b.cs),
            stride(b.rs),
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}

/// Forward on the host: `x` `[n · in]`, `w` `[in · out]`, `b` `[out]` → `[n · out]`.
pub fn dense_host(x: &[f32], w: &[f32], b: &[f32], n: usize, activation: DenseActivation) -> Vec<f32> {
    let out_dim = b.len();
    let input = x.len().checked_div(n).unwrap_or(0);
    let mut out = par_zeros(n * out_dim);
    if out_dim == 0 {
        return out;
    }
    out.par_chunks_mut(ROWS_PER_TASK * out_dim).enumerate().for_each(|(block, o)| {
        let rows = o.len() / out_dim;
        for row in o.chunks_exact_mut(out_dim) {
            row.copy_from_slice(b);
        }
        if input > 0 {
            let x = &x[block * ROWS_PER_TASK * input..][..rows * input];
            let a = View { values: x, rs: input, cs: 1 };
            matmul_into(o, rows, out_dim, input, a, View { values: w, rs: out_dim, cs: 1 }, true);
        }
        if activation == DenseActivation::Relu {
            o.iter_mut().for_each(|v| *v = v.max(0.0));
        }
    });
    out
}

/// Values per task of the elementwise passes.
const VALUES_PER_TASK: usize = 1 << 16;

/// `g ← g ⊙ [y > 0]`, in place, branch-free (a mask of the bits, so the loop vectorises).
pub fn relu_mask_in_place(y: &[f32], g: &mut [f32]) {
    let n = y.len().min(g.len());
    g[..n].par_chunks_mut(VALUES_PER_TASK).zip(y[..n].par_chunks(VALUES_PER_TASK)).for_each(|(g, y)| {
        for (g, y) in g.iter_mut().zip(y) {
            *g = f32::from_bits(g.to_bits() & u32::from(*y > 0.0).wrapping_neg());
        }
    });
}

/// `g ⊙ [y > 0]` (ReLU) or `g` on the host.
pub fn activation_backward_host(y: &[f32], g: &[f32], activation: DenseActivation) -> Vec<f32> {
    let mut out = g.to_vec();
    if activation == DenseActivation::Relu {
        relu_mask_in_place(y, &mut out);
    }
    out
}

/// `(xᵀ·g_z, Σ_rows g_z)` on the host: `x` `[N · in]`, `g_z` `[N · out]` → `[in · out]`, `[out]`.
/// Each block of [`ROWS_PER_TASK`] rows is one product; the blocks' sums are added in order.
pub fn weight_grad_host(x: &[f32], gz: &[f32], input: usize, out_dim: usize) -> (Vec<f32>, Vec<f32>) {
    let mut dw = vec![0f32; input * out_dim];
    let mut db = vec![0f32; out_dim];
    if input == 0 || out_dim == 0 {
        if out_dim > 0 {
            for row in gz.chunks_exact(out_dim) {
                db.iter_mut().zip(row).for_each(|(d, g)| *d += g);
            }
        }
        return (dw, db);
    }
    let blocks: Vec<(Vec<f32>, Vec<f32>)> = x
        .par_chunks(ROWS_PER_TASK * input)
        .zip(gz.par_chunks(ROWS_PER_TASK * out_dim))
        .map(|(x, g)| {
            let rows = x.len() / input;
            let mut w = vec![0f32; input * out_dim];
            // xᵀ: row i of the transpose is column i of x.
            let xt = View { values: x, rs: 1, cs: input };
            matmul_into(&mut w, input, out_dim, rows, xt, View { values: g, rs: out_dim, cs: 1 }, false);
            let mut b = vec![0f32; out_dim];
            for row in g.chunks_exact(out_dim) {
                b.iter_mut().zip(row).for_each(|(d, g)| *d += g);
            }
            (w, b)
        })
        .collect();
    for (w, b) in blocks {
        dw.iter_mut().zip(&w).for_each(|(d, v)| *d += v);
        db.iter_mut().zip(&b).for_each(|(d, v)| *d += v);
    }
    (dw, db)
}

/// `g_z·Wᵀ` on the host: `g_z` `[N · out]`, `w` `[in · out]` → `[N · in]`.
pub fn input_grad_host(gz: &[f32], w: &[f32], input: usize, out_dim: usize) -> Vec<f32> {
    let n = gz.len().checked_div(out_dim).unwrap_or(0);
    let mut out = par_zeros(n * input);
    if input == 0 || out_dim == 0 {
        return out;
    }
    out.par_chunks_mut(ROWS_PER_TASK * input).zip(gz.par_chunks(ROWS_PER_TASK * out_dim)).for_each(|(o, g)| {
        let rows = o.len() / input;
        // Wᵀ `[out, in]`: its row k is column k of W.
        let wt = View { values: w, rs: 1, cs: out_dim };
        matmul_into(o, rows, input, out_dim, View { values: g, rs: out_dim, cs: 1 }, wt, false);
    });
    out
}

/// The op from the backend's own tensor ops (NdArray, the `Cube` backends, and Flex's fallback
/// for a dtype other than `f32` or a strided tensor).
mod composed {
    use super::*;

    pub fn forward<B: Backend>(
        x: FloatTensor<B>,
        w: FloatTensor<B>,
        b: FloatTensor<B>,
        activation: DenseActivation,
    ) -> FloatTensor<B> {
        let out = b.shape()[0];
        let z = B::float_add(B::float_matmul(x, w), B::float_reshape(b, Shape::new([1, out])));
        match activation {
            DenseActivation::None => z,
            DenseActivation::Relu => B::relu(z),
        }
    }

    pub fn activation_backward<B: Backend>(
        y: FloatTensor<B>,
        grad: FloatTensor<B>,
        activation: DenseActivation,
    ) -> FloatTensor<B> {
        match activation {
            DenseActivation::None => grad,
            DenseActivation::Relu => B::relu_backward(y, grad),
        }
    }

    pub fn weight_grad<B: Backend>(x: FloatTensor<B>, gz: FloatTensor<B>) -> (FloatTensor<B>, FloatTensor<B>) {
        let out = gz.shape()[1];
        let db = B::float_reshape(B::float_sum_dim(gz.clone(), 0), Shape::new([out]));
        (B::float_matmul(B::float_transpose(x), gz), db)
    }

    pub fn input_grad<B: Backend>(gz: FloatTensor<B>, w: FloatTensor<B>) -> FloatTensor<B> {
        B::float_matmul(gz, B::float_transpose(w))
    }
}

fn flex_out(values: Vec<f32>, shape: [usize; 2]) -> FlexTensor {
    FlexTensor::from_data(TensorData::new(values, shape))
}

impl DenseOps for burn::backend::Flex {
    fn dense(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        act: DenseActivation,
    ) -> FloatTensor<Self> {
        let [n, input] = dims2::<Self>(&x);
        let fits = |bias: &[f32]| dims2::<Self>(&w) == [input, bias.len()];
        match (flex_f32(&x), flex_f32(&w), flex_f32(&b)) {
            // Shapes that do not fit go to Burn's ops, whose shape checks name the mismatch.
            (Some(xv), Some(wv), Some(bv)) if xv.len() == n * input && fits(bv) => {
                flex_out(dense_host(xv, wv, bv, n, act), [n, bv.len()])
            }
            _ => composed::forward::<Self>(x, w, b, act),
        }
    }

    fn dense_activation_backward(
        y: FloatTensor<Self>,
        mut grad: FloatTensor<Self>,
        act: DenseActivation,
    ) -> FloatTensor<Self> {
        if act == DenseActivation::None {
            return grad;
        }
        let shape = dims2::<Self>(&grad);
        let Some(yv) = flex_f32(&y) else { return composed::activation_backward::<Self>(y, grad, act) };
        // The gradient is this node's alone once consumed: mask it in place.
        if grad.dtype() == DType::F32
            && grad.is_contiguous()
            && let Some(g) = grad.try_storage_mut::<f32>().filter(|g| g.len() == yv.len())
        {
            relu_mask_in_place(yv, g);
            return grad;
        }
        match flex_f32(&grad) {
            Some(gv) => flex_out(activation_backward_host(yv, gv, act), shape),
            None => composed::activation_backward::<Self>(y, grad, act),
        }
    }

    fn dense_weight_grad(x: FloatTensor<Self>, gz: FloatTensor<Self>) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let ([rows, input], [grad_rows, out]) = (dims2::<Self>(&x), dims2::<Self>(&gz));
        match (flex_f32(&x), flex_f32(&gz)) {
            (Some(xv), Some(gv)) if rows == grad_rows => {
                let (dw, db) = weight_grad_host(xv, gv, input, out);
                (flex_out(dw, [input, out]), FlexTensor::from_data(TensorData::new(db, [out])))
            }
            _ => composed::weight_grad::<Self>(x, gz),
        }
    }

    fn dense_input_grad(gz: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
        let ([n, out], [input, w_out]) = (dims2::<Self>(&gz), dims2::<Self>(&w));
        match (flex_f32(&gz), flex_f32(&w)) {
            (Some(gv), Some(wv)) if out == w_out => flex_out(input_grad_host(gv, wv, input, out), [n, input]),
            _ => composed::input_grad::<Self>(gz, w),
        }
    }
}

/// The CPU and GPU backends other than Flex: their own tensor ops, under one autodiff node.
macro_rules! composed_dense {
    ($($backend:ty),*) => {$(
        impl DenseOps for $backend {
            fn dense(
                x: FloatTensor<Self>,
                w: FloatTensor<Self>,
                b: FloatTensor<Self>,
                act: DenseActivation,
            ) -> FloatTensor<Self> {
                composed::forward::<Self>(x, w, b, act)
            }

            fn dense_activation_backward(
                y: FloatTensor<Self>,
                grad: FloatTensor<Self>,
                act: DenseActivation,
            ) -> FloatTensor<Self> {
                composed::activation_backward::<Self>(y, grad, act)
            }

            fn dense_weight_grad(
                x: FloatTensor<Self>,
                gz: FloatTensor<Self>,
            ) -> (FloatTensor<Self>, FloatTensor<Self>) {
                composed::weight_grad::<Self>(x, gz)
            }

            fn dense_input_grad(gz: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
                composed::input_grad::<Self>(gz, w)
            }
        }
    )*};
}

composed_dense!(burn::backend::NdArray, burn_cubecl::CubeBackend);

/// The backward step: the gradients of `x`, `W` and `b` from the output's.
#[derive(Debug)]
struct DenseBackward;

impl<B: DenseOps> Backward<B, 3> for DenseBackward {
    /// The input, the weight, the output and the activation.
    type State = (FloatTensor<B>, FloatTensor<B>, FloatTensor<B>, DenseActivation);

    fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _checkpointer: &mut Checkpointer) {
        let (x, w, y, activation) = ops.state;
        let grad = grads.consume::<B>(&ops.node);
        let gz = B::dense_activation_backward(y, grad, activation);
        let [x_node, w_node, b_node] = ops.parents;
        if w_node.is_some() || b_node.is_some() {
            let (dw, db) = B::dense_weight_grad(x, gz.clone());
            if let Some(node) = w_node {
                grads.register::<B>(node.id, dw);
            }
            if let Some(node) = b_node {
                grads.register::<B>(node.id, db);
            }
        }
        if let Some(node) = x_node {
            grads.register::<B>(node.id, B::dense_input_grad(gz, w));
        }
    }
}

impl<B: DenseOps, C: CheckpointStrategy> DenseOps for Autodiff<B, C> {
    fn dense(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        act: DenseActivation,
    ) -> FloatTensor<Self> {
        match DenseBackward.prepare::<C>([x.node(), w.node(), b.node()]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (x, w) = (x.into_primitive(), w.into_primitive());
                let y = B::dense(x.clone(), w.clone(), b.into_primitive(), act);
                prep.finish((x, w, y.clone(), act), y)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(B::dense(x.into_primitive(), w.into_primitive(), b.into_primitive(), act))
            }
        }
    }

    fn dense_activation_backward(
        y: FloatTensor<Self>,
        grad: FloatTensor<Self>,
        act: DenseActivation,
    ) -> FloatTensor<Self> {
        let inner = <Self as AutodiffBackend>::inner;
        <Self as AutodiffBackend>::from_inner(B::dense_activation_backward(inner(y), inner(grad), act))
    }

    fn dense_weight_grad(x: FloatTensor<Self>, gz: FloatTensor<Self>) -> (FloatTensor<Self>, FloatTensor<Self>) {
        let inner = <Self as AutodiffBackend>::inner;
        let (dw, db) = B::dense_weight_grad(inner(x), inner(gz));
        (<Self as AutodiffBackend>::from_inner(dw), <Self as AutodiffBackend>::from_inner(db))
    }

    fn dense_input_grad(gz: FloatTensor<Self>, w: FloatTensor<Self>) -> FloatTensor<Self> {
        let inner = <Self as AutodiffBackend>::inner;
        <Self as AutodiffBackend>::from_inner(B::dense_input_grad(inner(gz), inner(w)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `C = A·B` by the definition, in `f64`.
    fn naive(a: &[f32], b: &[f32], m: usize, k: usize, n: usize) -> Vec<f64> {
        (0..m * n)
            .map(|at| (0..k).map(|p| f64::from(a[(at / n) * k + p]) * f64::from(b[p * n + at % n])).sum())
            .collect()
    }

    fn values(count: usize, seed: u64) -> Vec<f32> {
        let mut rng = nerf_data::Rng::new(seed, 7);
        (0..count).map(|_| rng.uniform_in(-1.0, 1.0) as f32).collect()
    }

    #[test]
    fn the_host_layer_and_its_gradients_are_the_products_by_definition() {
        // 2 500 rows: two full blocks and a partial one.
        let (n, input, out) = (2_500, 7, 5);
        let (x, w, b, g) = (values(n * input, 1), values(input * out, 2), values(out, 3), values(n * out, 4));
        let y = dense_host(&x, &w, &b, n, DenseActivation::Relu);
        let z = naive(&x, &w, n, input, out);
        for (i, (y, z)) in y.iter().zip(&z).enumerate() {
            let want = (z + f64::from(b[i % out])).max(0.0);
            assert!((f64::from(*y) - want).abs() < 1e-5, "y[{i}] = {y}, want {want}");
        }
        let gz = activation_backward_host(&y, &g, DenseActivation::Relu);
        assert!(gz.iter().zip(&y).all(|(g, y)| *y > 0.0 || *g == 0.0));
        assert!(gz.iter().filter(|g| **g != 0.0).count() > n * out / 4, "the mask keeps some");
        let (dw, db) = weight_grad_host(&x, &gz, input, out);
        let xt: Vec<f32> = (0..input * n).map(|at| x[(at % n) * input + at / n]).collect();
        for (got, want) in dw.iter().zip(naive(&xt, &gz, input, n, out)) {
            assert!((f64::from(*got) - want).abs() < 1e-3, "dW {got} against {want}");
        }
        for (j, got) in db.iter().enumerate() {
            let want: f64 = gz.iter().skip(j).step_by(out).map(|v| f64::from(*v)).sum();
            assert!((f64::from(*got) - want).abs() < 1e-3, "db {got} against {want}");
        }
        let dx = input_grad_host(&gz, &w, input, out);
        let wt: Vec<f32> = (0..out * input).map(|at| w[(at % input) * out + at / input]).collect();
        for (got, want) in dx.iter().zip(naive(&gz, &wt, n, out, input)) {
            assert!((f64::from(*got) - want).abs() < 1e-5, "dx {got} against {want}");
        }
    }

    #[test]
    fn no_rows_and_no_inputs_give_empty_and_bias_only_layers() {
        assert!(dense_host(&[], &[0.5; 6], &[1.0, 2.0], 0, DenseActivation::None).is_empty());
        // No inputs: each of the 3 rows is the bias, ReLU'd.
        assert_eq!(dense_host(&[], &[], &[1.0, -2.0], 3, DenseActivation::Relu), [1.0, 0.0].repeat(3));
        let (dw, db) = weight_grad_host(&[], &[0.5, 1.5, 2.0, -1.0], 0, 2);
        assert!(dw.is_empty());
        assert_eq!(db, vec![2.5, 0.5]);
    }
}
