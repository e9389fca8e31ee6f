//! Ctrl-C during a fit: the first SIGINT asks the training loop to stop after the step under
//! way, with a checkpoint of it (`nerf_core::train::request_stop`; the fit then exits 130); a
//! second ends the process at once, as Ctrl-C always does. SIGTERM is taken the same way: it
//! is what Slurm sends a job it requeues, preempts or runs out of time (`KillWait` seconds
//! before SIGKILL), so such a task leaves a checkpoint of its last step for `fit --resume`.
//! Installed only while a fit trains, so that both end every other command (and
//! `fit --view`'s serving) as usual.

/// The handler, installed while it lives.
pub struct InterruptGuard(());

#[cfg(all(target_os = "linux", target_env = "gnu"))]
extern "C" fn on_interrupt(_: libc::c_int) {
    nerf_core::train::request_stop();
    // SAFETY: `signal` is async-signal-safe; the next signal gets the default action.
    #[allow(unsafe_code)]
    unsafe {
        libc::signal(libc::SIGINT, libc::SIG_DFL);
        libc::signal(libc::SIGTERM, libc::SIG_DFL);
    }
}

impl InterruptGuard {
    /// Installs the handler (withdrawing any request left from before).
    pub fn install() -> Self {
        nerf_core::train::clear_stop_request();
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: the handler only stores an atomic and calls `signal`, both async-signal-safe.
        #[allow(unsafe_code)]
        unsafe {
            libc::signal(libc::SIGINT, on_interrupt as *const () as libc::sighandler_t);
            libc::signal(libc::SIGTERM, on_interrupt as *const () as libc::sighandler_t);
        }
        Self(())
    }
}

impl Drop for InterruptGuard {
    fn drop(&mut self) {
        #[cfg(all(target_os = "linux", target_env = "gnu"))]
        // SAFETY: restoring the default disposition.
        #[allow(unsafe_code)]
        unsafe {
            libc::signal(libc::SIGINT, libc::SIG_DFL);
            libc::signal(libc::SIGTERM, libc::SIG_DFL);
        }
    }
}
