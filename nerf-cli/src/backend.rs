//! The one place that turns a config's `backend` into a Burn [`Device`].

use burn::prelude::*;
use burn::tensor::DeviceKind;
use nerf_core::config::Backend;

/// The (non-autodiff) device for `backend`. The trainers enable autodiff themselves.
#[allow(deprecated)] // Device::ndarray: burn-ndarray is deprecated upstream, kept for comparisons
pub fn device(backend: Backend) -> Device {
    match backend {
        Backend::Flex => Device::flex(),
        Backend::Ndarray => Device::ndarray(),
        Backend::Wgpu => Device::wgpu(DeviceKind::DefaultDevice),
    }
}

/// Whether `backend` can run here: wgpu needs an adapter (a GPU, or Mesa's lavapipe from the
/// `mesa-vulkan-drivers` and `libvulkan1` packages on a CPU-only machine). Runs one tiny op
/// and catches the panic Burn raises when no adapter exists.
pub fn available(backend: Backend) -> Result<(), String> {
    if backend != Backend::Wgpu {
        return Ok(());
    }
    if let Some(problem) = gl_fallback() {
        return Err(problem);
    }
    // A sum and a small matmul, checked: an adapter that cannot run or compile the kernels
    // panics, and one that computes them wrong is named.
    let probe = std::panic::catch_unwind(|| {
        let d = device(Backend::Wgpu);
        let t = Tensor::<1>::from_floats([1.0f32, 2.0], &d);
        let m = Tensor::<2>::from_floats([[1.0f32, 2.0], [3.0, 4.0]], &d);
        (t.sum().into_scalar::<f32>(), m.clone().matmul(m).sum().into_scalar::<f32>())
    });
    match probe {
        Ok((sum, product)) if (sum - 3.0).abs() < 1e-6 && (product - 54.0).abs() < 1e-4 => Ok(()),
        Ok((sum, product)) => Err(format!(
            "the wgpu adapter computed 1 + 2 = {sum} and the sum of [[1, 2], [3, 4]]² = {product} (not 54)"
        )),
        Err(panic) => {
            let msg = panic
                .downcast_ref::<String>()
                .cloned()
                .or_else(|| panic.downcast_ref::<&str>().map(|s| (*s).to_owned()))
                .unwrap_or_else(|| "unknown panic".into());
            Err(format!(
                "no usable wgpu adapter ({msg}); on a machine without a GPU install Mesa's \
                 software Vulkan driver: apt-get install mesa-vulkan-drivers libvulkan1"
            ))
        }
    }
}

/// Where no Vulkan driver is installed, wgpu on Linux falls back to OpenGL (Mesa's llvmpipe
/// on a CPU-only machine), which runs this project's kernels, slowly: the quickstart's first
/// 20 steps ran at 54 rays/s there against 1026 on flex, on the same 2-core machine and equally
/// loaded (docs/reliability.md), so a fit looks hung. That is refused with what to install,
/// unless `NERF_ALLOW_GL=1`.
fn gl_fallback() -> Option<String> {
    if !cfg!(target_os = "linux") || std::env::var_os("NERF_ALLOW_GL").is_some_and(|v| v == "1") {
        return None;
    }
    if vulkan_driver_present() {
        return None;
    }
    Some(
        "no Vulkan driver is installed, so wgpu would fall back to OpenGL, which runs these kernels about 20× \
         slower than the CPU backends; install one (on a machine without a GPU, Mesa's software driver: apt-get \
         install mesa-vulkan-drivers libvulkan1), use backend = \"flex\", or set NERF_ALLOW_GL=1 to run on GL \
         anyway"
            .to_owned(),
    )
}

// The one Vulkan-driver detector, shared with the test crates' build scripts (`tests/skips.rs`).
include!("vulkan_icd.rs");

/// The device for `backend` after checking it can run here: the error names the backend and
/// says how to get a CPU adapter for wgpu.
pub fn usable_device(backend: Backend) -> anyhow::Result<Device> {
    available(backend).map_err(|e| anyhow::anyhow!("backend \"{backend}\": {e}"))?;
    Ok(device(backend))
}
