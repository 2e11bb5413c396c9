//! `funnelrt`: the command line. Parses, loads and validates at setup, runs, reports; exit code
//! 0 on success, 1 on any error (bad scenario, unavailable controller, failed run), 2 on bad
//! usage.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};
use funnelrt::controllers::ControllerChoice;
use funnelrt::simulate::{SimError, default_out_dir, simulate_scenario};
use funnelrt_shared::scenario::Scenario;

/// Funnel tracking control of underactuated, non-minimum-phase multibody systems
/// (servo-constraint feedforward + funnel feedback).
#[derive(Parser)]
#[command(
    name = "funnelrt",
    version,
    propagate_version = true,
    after_help = "Example:\n  funnelrt simulate scenarios/b-mismatch.toml --controller ff+fb\n\n\
                  Exit codes: 0 success; 1 bad scenario, unavailable controller or failed run; \
                  2 bad usage.\nTheory and methods: docs/ in the repository."
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scenario in one process, faster than real time, and record it.
    ///
    /// The plant (the scenario's TRUE model with its disturbances and sensor noise) is
    /// integrated at the control rate with the input held over each period; the controller
    /// sees only the measurements. Writes into the output directory:
    ///   run.csv       one row per control sample: t, q1..qn, v1..vn, u1..um, uff1..uffm,
    ///                 ufb1..ufbm, y1..ym, yref1..yrefm, e_norm, funnel (true state and
    ///                 output; funnel = allowed |e| = 1/phi(t))
    ///   summary.json  max_e, rms_e, min_margin, max_u, max_ufb, max_ufb_late, rms_ufb,
    ///                 max_g, max_gv, samples, deadline_misses, scenario, controller, rate_hz
    ///   plot.svg      |e| inside the funnel (log scale) and the inputs over time
    /// and prints the summary. A run that fails midway still writes what it recorded and
    /// exits with code 1.
    #[command(verbatim_doc_comment)]
    Simulate(SimulateArgs),
}

#[derive(Args)]
struct SimulateArgs {
    /// Scenario file (TOML), e.g. scenarios/b-mismatch.toml.
    scenario: PathBuf,
    /// Controller: none (zero input), ff (feedforward), fb (funnel feedback), ff+fb.
    #[arg(long, value_enum, default_value_t = ControllerChoice::None)]
    controller: ControllerChoice,
    /// Output directory [default: out/<scenario name>-<controller>].
    #[arg(long)]
    out: Option<PathBuf>,
}

fn simulate(args: &SimulateArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir(&scenario, args.controller));
    match simulate_scenario(&scenario, args.controller, &out) {
        Ok(summary) => {
            println!("{}", serde_json::to_string_pretty(&summary)?);
            println!("wrote {}/{{run.csv,summary.json,plot.svg}}", out.display());
            Ok(())
        }
        Err(e) => {
            if let SimError::Run { summary, .. } = &e {
                println!("{}", serde_json::to_string_pretty(summary)?);
            }
            Err(e).with_context(|| format!("simulating {}", args.scenario.display()))
        }
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Command::Simulate(args) => simulate(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
