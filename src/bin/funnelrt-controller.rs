//! The real-time controller process (`funnelrt-controller --help`); logic in
//! `funnelrt_controller::cli`.
fn main() -> std::process::ExitCode {
    funnelrt_controller::cli::main()
}
