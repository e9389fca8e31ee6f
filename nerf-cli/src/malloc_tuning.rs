//! glibc's malloc, tuned for training's allocation pattern.
//!
//! Every training step allocates and frees the same tensors again, from kilobytes to hundreds
//! of megabytes. With glibc's defaults a block above the mmap threshold (128 KiB at start,
//! raised as blocks are freed, at most 32 MiB) comes from a fresh `mmap` and goes back with
//! `munmap`, and the top of the heap is trimmed back to the kernel once 128 KiB is free there:
//! each step then faults its big buffers in page by page again. Raising the mmap threshold to
//! 1 GiB, the trim threshold to 2 GiB and the top pad to 256 MiB keeps those pages mapped and
//! reused. On a 2-core Xeon this made the image fit 1.5×, plain NeRF 1.6×, ngp 1.14× and the
//! MPI 1.23× faster, for 20 % more peak memory on the MPI and none elsewhere, ahead of
//! mimalloc and jemalloc (docs/results/allocator.md has the table and the command).
//!
//! `NERF_MALLOC=default` leaves glibc's settings alone (the comparison's baseline). Elsewhere
//! than glibc on Linux this does nothing.

/// Applies the settings unless `NERF_MALLOC=default`; returns whether they were applied.
pub fn tune_malloc() -> bool {
    if std::env::var_os("NERF_MALLOC").is_some_and(|v| v == "default") {
        return false;
    }
    apply()
}

#[cfg(all(target_os = "linux", target_env = "gnu"))]
fn apply() -> bool {
    const MIB: i32 = 1 << 20;
    let settings =
        [(libc::M_MMAP_THRESHOLD, 1024 * MIB), (libc::M_TRIM_THRESHOLD, i32::MAX), (libc::M_TOP_PAD, 256 * MIB)];
    // SAFETY: mallopt only changes malloc's parameters; it is called before any other thread
    // exists, and each value is within the range glibc documents for its parameter.
    #[allow(unsafe_code)]
    settings.iter().all(|&(param, value)| unsafe { libc::mallopt(param, value) } == 1)
}

#[cfg(not(all(target_os = "linux", target_env = "gnu")))]
fn apply() -> bool {
    false
}
