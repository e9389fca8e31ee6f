//! `nerf-cli`: all logic lives in the library; this only hands over the arguments.

fn main() -> std::process::ExitCode {
    nerf_cli::main_with_args(std::env::args_os())
}
