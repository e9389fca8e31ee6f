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
    let probe = std::panic::catch_unwind(|| {
        let d = device(Backend::Wgpu);
        let t = Tensor::<1>::from_floats([1.0f32, 2.0], &d);
        t.sum().into_scalar::<f32>()
    });
    match probe {
        Ok(v) if (v - 3.0).abs() < 1e-6 => Ok(()),
        Ok(v) => Err(format!("the wgpu adapter computed 1 + 2 = {v}")),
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

/// The device for `backend` after checking it can run here: the error names the backend and
/// says how to get a CPU adapter for wgpu.
pub fn usable_device(backend: Backend) -> anyhow::Result<Device> {
    available(backend).map_err(|e| anyhow::anyhow!("backend \"{}\": {e}", backend.name()))?;
    Ok(device(backend))
}
