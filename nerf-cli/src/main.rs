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
    nerf_cli::main_with_args(std::env::args_os())
}
