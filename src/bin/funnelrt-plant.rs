//! The real-time plant process (`funnelrt-plant --help`); logic in `funnelrt::run::plant_cli`.
fn main() -> std::process::ExitCode {
    funnelrt::run::plant_cli::main()
}
