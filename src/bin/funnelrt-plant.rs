//! The real-time plant process (`funnelrt-plant --help`); logic in `funnelrt_plant::cli`.
fn main() -> std::process::ExitCode {
    funnelrt_plant::cli::main()
}
