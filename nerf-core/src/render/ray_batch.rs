//! A batch of rays as tensors on the model's device.

use burn::prelude::*;
use nerf_data::RayBatchCpu;

/// A batch of rays as tensors.
#[derive(Debug, Clone)]
pub struct RayBatch {
    /// `[rays, 3]`
    pub origins: Tensor<2>,
    /// `[rays, 3]`, unnormalised (see `nerf_data::Camera`)
    pub directions: Tensor<2>,
    /// `[rays, 1]`
    pub near: Tensor<2>,
    /// `[rays, 1]`
    pub far: Tensor<2>,
    /// `[rays, 3]` the colour behind each ray (the data composited its target on the same).
    pub background: Tensor<2>,
}

impl RayBatch {
    /// Uploads a CPU batch; returns the rays and the target colours `[rays, 3]`.
    pub fn from_cpu(batch: &RayBatchCpu, device: &Device) -> (Self, Tensor<2>) {
        let n = batch.len();
        let t2 = |v: &[f32], cols: usize| Tensor::<2>::from_data(TensorData::new(v.to_vec(), [n, cols]), device);
        (
            Self {
                origins: t2(&batch.origins, 3),
                directions: t2(&batch.directions, 3),
                near: t2(&batch.near, 1),
                far: t2(&batch.far, 1),
                background: t2(&batch.background, 3),
            },
            t2(&batch.colors, 3),
        )
    }
}
