//! The real-time controller process (`funnelrt-controller --help`); logic in
//! `funnelrt::run::controller_cli`.
fn main() -> std::process::ExitCode {
    funnelrt::run::controller_cli::main()
}
