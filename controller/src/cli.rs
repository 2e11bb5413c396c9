//! `funnelrt-controller`: the controller process's command line and setup. Loads the scenario,
//! gets the feedforward table (the `--table` file, or generated here when the process is started
//! alone without one), builds the law with [`crate::choice::control_law`] (the same one
//! `simulate` uses) against the NOMINAL model, and runs [`crate::process::run`].

use std::path::PathBuf;

use clap::Parser;
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::process_args::ProcessArgs;
use funnelrt_shared::scenario::{Scenario, rest_output};
use funnelrt_shared::timing::Timing;
use funnelrt_shared::with_system;

use crate::choice::{ControllerChoice, control_law};
use crate::funnel::setup::InternalModel;
use crate::process::{self, ControllerReport, LoopModel, ProcessConfig};
use crate::run_table::{FeedforwardOptions, table_for_run};

/// The real-time controller process of funnelrt (`funnelrt controller` or the binary
/// `funnelrt-controller`; normally started by `funnelrt run`).
///
/// Wakes at absolute deadlines start + k·T (T from the scenario's control.rate_hz), reads the
/// newest plant state, runs the law and publishes the input and telemetry. A stale state (no
/// new valid state for more than --stale-periods periods) commands the feedforward alone at the
/// predicted time for --stale-grace-periods periods, then the safe input with the feedback off
/// (a missing first state: the safe input); bad states are rejected and counted. Ends after answering the state
/// at the horizon's end (or at --max-seconds, or on SIGINT/SIGTERM) and writes controller.csv
/// and controller.json into --out.
#[derive(Parser, Debug)]
#[command(name = "funnelrt-controller", version)]
pub struct ControllerArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Controller: none (zero input), ff, fb, ff+fb, ff+lqr.
    #[arg(long, value_enum, default_value_t = ControllerChoice::None)]
    pub controller: ControllerChoice,
    /// Services, output (controller.csv, controller.json), core and scheduling.
    #[command(flatten)]
    pub process: ProcessArgs,
    /// The state is stale after this many periods without a new valid one.
    #[arg(long, default_value_t = 3)]
    pub stale_periods: u32,
    /// After the state went stale, command the feedforward at the predicted time open loop
    /// (feedback off) for this many periods before the safe input (0..=1000; 0 = the safe
    /// input at once; laws without a feedforward go safe at once). The default 10 covers the
    /// stalls of a few ms seen on this VM, over which the feedforward kept the error 5x closer
    /// to an undisturbed run than the safe input (docs/benchmarks.md, "Stale state").
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(0..=1000))]
    pub stale_grace_periods: u32,
    /// The safe input (every actuator; N or N·m).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub safe_input: f64,
    /// Reject states with any |q|, |v|, |y| above this.
    #[arg(long, default_value_t = 1e3)]
    pub state_bound: f64,
    /// Stop after this many seconds of cycles [default: horizon + 30 s].
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Give up when no plant state arrived within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    pub first_state_timeout: f64,
    /// Feedforward table file (from `funnelrt feedforward`; `funnelrt run` passes the one it
    /// solved) [default: solved here at setup, when the law needs one].
    #[arg(long)]
    pub table: Option<PathBuf>,
}

/// Runs the controller process with `args`; the report on success.
pub fn run(args: &ControllerArgs) -> anyhow::Result<ControllerReport> {
    let scenario = Scenario::load(&args.scenario)?;
    if args.state_bound.is_nan() || args.state_bound <= 0.0 || !args.safe_input.is_finite() {
        anyhow::bail!("--state-bound must be > 0 and --safe-input finite");
    }
    let timing = Timing::of(&scenario);
    let horizon = scenario.horizon[1] - scenario.horizon[0];
    let max_seconds = args.max_seconds.unwrap_or(horizon + 30.0);
    if !(max_seconds > 0.0 && max_seconds.is_finite()) {
        anyhow::bail!("--max-seconds must be > 0");
    }
    let config = ProcessConfig {
        runtime: args.process.runtime(timing.period)?,
        max_cycles: process::cycles_for(max_seconds, timing.period, 0.0),
        first_state_timeout_cycles: process::cycles_for(
            args.first_state_timeout,
            timing.period,
            0.0,
        ),
    };
    with_system!(&scenario.system, |model, _, rest| run_model(
        &scenario, model, rest, &timing, args, &config
    ))
}

fn run_model<Mo, const N: usize, const L: usize, const M: usize>(
    scenario: &Scenario,
    model: &Mo,
    rest: &Vector<N>,
    timing: &Timing,
    args: &ControllerArgs,
    config: &ProcessConfig,
) -> anyhow::Result<ControllerReport>
where
    Mo: Model<N, L, M> + InternalModel<N> + Clone + Send + Sync + 'static,
{
    let reference = scenario.reference(rest_output(model, rest));
    let ff_options = FeedforwardOptions {
        table: args.table.clone(),
        ..FeedforwardOptions::default()
    };
    let table = if args.controller.needs_table() {
        if ff_options.table.is_none() {
            eprintln!("funnelrt-controller: no --table given: solving the feedforward table here");
        }
        Some(table_for_run(scenario, &ff_options)?)
    } else {
        None
    };
    let mut law = control_law(
        args.controller,
        scenario,
        model,
        &reference,
        table.as_ref(),
        &ff_options,
    )?;
    let loop_model = LoopModel {
        period: timing.period,
        stale_periods: args.stale_periods,
        stale_grace_periods: args.stale_grace_periods,
        safe_input: Vector::<M>::repeat(args.safe_input),
        state_bound: args.state_bound,
        t_end: timing.t0 + timing.period.times(timing.steps as i64),
    };
    Ok(process::run(loop_model, law.as_mut(), config)?)
}

/// `main` of the `funnelrt-controller` binary: exit 0 when the horizon's end was answered.
pub fn main() -> std::process::ExitCode {
    main_with(&ControllerArgs::parse())
}

/// The controller process with parsed arguments (`funnelrt controller` and the `funnelrt-controller`
/// binary): reports on stderr, exit 0 when the run completed.
pub fn main_with(args: &ControllerArgs) -> std::process::ExitCode {
    match run(args) {
        Ok(report) => {
            eprintln!(
                "funnelrt-controller: {} ({} cycles, {} law, {} stale, {} deadline misses)",
                report.end_reason,
                report.cycles,
                report.law_cycles,
                report.stale_cycles,
                report.deadline_misses
            );
            for line in report.fault_lines() {
                eprintln!("funnelrt-controller: {line}");
            }
            if report.completed {
                std::process::ExitCode::SUCCESS
            } else {
                std::process::ExitCode::FAILURE
            }
        }
        Err(e) => {
            eprintln!("funnelrt-controller: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
