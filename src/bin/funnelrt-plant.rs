//! The real-time plant process (`funnelrt-plant --help`); logic in `funnelrt_plant_process::cli`.
fn main() -> std::process::ExitCode {
    funnelrt_plant_process::cli::main()
}
