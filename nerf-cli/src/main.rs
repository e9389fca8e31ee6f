//! `nerf-cli`: all logic lives in the library; this only hands over the arguments.

fn main() -> std::process::ExitCode {
    nerf_cli::malloc_tuning::tune_malloc();
    // Burn materialises restored optimizer state on `Device::default()`, which prefers wgpu
    // over the CPU backends and panics where no adapter exists. Pin the default to the CPU
    // backend (restored tensors then move to the configured device on the next step).
    if std::env::var_os("BURN_DEVICE").is_none() {
        // SAFETY: nothing else runs yet: no other thread can read the environment.
        #[allow(unsafe_code)]
        unsafe {
            std::env::set_var("BURN_DEVICE", "flex");
        }
    }
    // A closed pipe ends the command quietly, as it ends `ls | head`: Rust ignores SIGPIPE, so
    // without this a write to a reader that has gone panics in `println!`.
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: restoring a signal's default disposition before any thread starts.
    #[allow(unsafe_code)]
    unsafe {
        libc::signal(libc::SIGPIPE, libc::SIG_DFL);
    }
    nerf_cli::main_with_args(std::env::args_os())
}
