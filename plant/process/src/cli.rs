//! `funnelrt-plant`: the plant process's command line and setup. Loads the scenario, builds the
//! chosen plant (the controller is not told which) and its initial state, and hands it to
//! [`crate::run`]. The plant never solves the feedforward: a scenario that starts on
//! the table's initial state reads the `--table` file (`funnelrt run` passes the one it solved).

use std::path::PathBuf;

use clap::{Parser, ValueEnum};
use funnelrt_shared::model::{Dimensions, Model, Vector};
use funnelrt_shared::process_args::ProcessArgs;
use funnelrt_shared::scenario::{InitialState, NoiseSpec, Scenario};
use funnelrt_shared::table::FeedforwardTable;
use funnelrt_shared::time::Nanos;
use funnelrt_shared::timing::Timing;
use funnelrt_shared::with_system;

use funnelrt_plant::initial::InitialStateOf;
use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};

use crate::replay::ReplayPlant;
use crate::{PlantLoopModel, PlantProcessConfig, PlantReport, Stall};

/// Which plant runs behind the controller.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum PlantChoice {
    /// Everything the scenario's `[plant]` section says: its parameters, disturbances, noise.
    Scenario,
    /// The controller's nominal model, exact: no parameter change, disturbance or noise.
    Nominal,
    /// The scenario's plant parameters only.
    Perturbed,
    /// The nominal model with the scenario's disturbances.
    Disturbed,
    /// The nominal model with the scenario's sensor noise.
    Noisy,
}

/// The real-time plant process of funnelrt (`funnelrt plant` or the binary `funnelrt-plant`;
/// normally started by `funnelrt run`).
///
/// Integrates the scenario's plant paced to the wall clock, publishes its measured state every
/// period and holds the newest controller input (zero-order hold). It waits for the controller's
/// first input, aligns its period grid to the controller's deadlines (docs/protocol.md), and
/// applies the safe input when no valid input arrived within the input timeout. Writes
/// plant.csv and plant.json into --out at the end, also after SIGINT/SIGTERM.
#[derive(Parser, Debug)]
#[command(name = "funnelrt-plant", version)]
pub struct PlantArgs {
    /// Scenario file (TOML).
    pub scenario: PathBuf,
    /// Which plant: the scenario's, or one deviation of it alone.
    #[arg(long, value_enum, default_value_t = PlantChoice::Scenario)]
    pub plant: PlantChoice,
    /// Services, output (plant.csv, plant.json), core and scheduling.
    #[command(flatten)]
    pub process: ProcessArgs,
    /// Apply the safe input when no new valid input arrived for this many periods.
    #[arg(long, default_value_t = 5)]
    pub input_timeout_periods: u32,
    /// The safe input (every actuator; N or N·m).
    #[arg(long, default_value_t = 0.0, allow_negative_numbers = true)]
    pub safe_input: f64,
    /// Reject inputs with any |u| above this (N or N·m).
    #[arg(long, default_value_t = 1e3)]
    pub input_bound: f64,
    /// Give up when no controller input arrived within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    pub start_timeout: f64,
    /// When to read the newest input, as a fraction of the period after the controller's
    /// deadline (0.1..=0.6; the state is published 0.25 before it, and the plant integrates in
    /// what is left of the period) [default: 0.25, a quarter period]. `funnelrt run
    /// --two-hosts` passes 0.5, giving the input's way across the link half a period
    /// (docs/protocol.md, "Two hosts").
    #[arg(long)]
    pub input_phase: Option<f64>,
    /// Feedforward table file (from `funnelrt feedforward`), read only when the scenario's
    /// `plant.initial.kind = "feedforward"` (its first row is the initial state); required then.
    #[arg(long)]
    pub table: Option<PathBuf>,
    /// Replay a recorded run instead of simulating, whatever the controller commands, in
    /// lock-step: the next recorded state is published once the answer to the last one
    /// arrived (at most 5 s later), so none is skipped. A plant.csv (its true states) or a
    /// controller.csv (the measured states its law ran on, in order; reproduces that
    /// controller's commands bit for bit). --plant does not apply.
    #[arg(long)]
    pub replay: Option<PathBuf>,
    /// Run in lock-step instead of on the real-time grid: state k + 1 is published once the
    /// answer to state k arrived (at most 5 s later), so every state is answered by the input
    /// computed from it, whatever the machine's load, and the run equals `funnelrt simulate`
    /// bit for bit (a regression check of the two-process path; no timing is measured).
    /// Always on with --replay.
    #[arg(long)]
    pub lock_step: bool,
    /// Fault injection: stop publishing states at this simulated time (s, within the horizon)
    /// for --stall-periods periods, integrating on with the newest input held, as a lost
    /// sensor link would; tests and measures the controller's stale handling.
    #[arg(long, requires = "stall_periods")]
    pub stall_at: Option<f64>,
    /// Length of the --stall-at stall in periods (1..=100000).
    #[arg(long, requires = "stall_at", value_parser = clap::value_parser!(u64).range(1..=100_000))]
    pub stall_periods: Option<u64>,
}

/// Runs the plant process with `args`; the report on success.
pub fn run(args: &PlantArgs) -> anyhow::Result<PlantReport> {
    let scenario = Scenario::load(&args.scenario)?;
    if args.input_bound.is_nan() || args.input_bound <= 0.0 || !args.safe_input.is_finite() {
        anyhow::bail!("--input-bound must be > 0 and --safe-input finite");
    }
    if args.input_timeout_periods == 0 {
        anyhow::bail!("--input-timeout-periods must be at least 1");
    }
    let timing = Timing::of(&scenario);
    let config = process_config(args, &timing)?;
    if let Some(path) = &args.replay {
        return with_system!(&scenario.system, Mdl, |_, _, _| {
            replay::<{ Mdl::N }, { Mdl::M }>(path, &timing, args, &config)
        });
    }
    let mut spec = PlantConfig::from_spec(&scenario.plant);
    let choice = args.plant;
    if !matches!(choice, PlantChoice::Scenario | PlantChoice::Disturbed) {
        spec.disturbances.clear();
    }
    if !matches!(choice, PlantChoice::Scenario | PlantChoice::Noisy) {
        spec.noise = NoiseSpec::default();
    }
    let nominal_params = !matches!(choice, PlantChoice::Scenario | PlantChoice::Perturbed);
    let table = if scenario.plant.initial == InitialState::Feedforward {
        let path = args.table.as_ref().ok_or_else(|| {
            anyhow::anyhow!(
                "{}: plant.initial.kind = \"feedforward\" needs --table FILE (from `funnelrt \
                 feedforward`; `funnelrt run` passes its own)",
                args.scenario.display()
            )
        })?;
        Some(FeedforwardTable::read_for_scenario(path, &scenario)?)
    } else {
        None
    };
    let report = with_system!(&scenario.system, |model, plant, rest| {
        #[allow(clippy::clone_on_copy)] // the built-in models are Copy, the file models not
        let plant_model = if nominal_params {
            model.clone()
        } else {
            plant.clone()
        };
        let initial = InitialStateOf::initial_state(
            model,
            &plant_model,
            rest,
            &scenario.plant.initial,
            table.as_ref().map(|t| t.initial_state()),
        )?;
        run_model(plant_model, &spec, initial, &timing, args, &config)?
    });
    Ok(report)
}

fn process_config(args: &PlantArgs, timing: &Timing) -> anyhow::Result<PlantProcessConfig> {
    let (lead, mut input_delay) = PlantProcessConfig::default_phases(timing.period);
    if let Some(phase) = args.input_phase {
        if !(0.1..=0.6).contains(&phase) {
            anyhow::bail!(
                "--input-phase {phase}: allowed 0.1 to 0.6 (fraction of the period after the \
                 controller's deadline)"
            );
        }
        input_delay = Nanos((timing.period.0 as f64 * phase).round() as i64);
    }
    let stall = match (args.stall_at, args.stall_periods) {
        (Some(at), Some(periods)) => {
            let k = (at - timing.t0.as_secs_f64()) / timing.period.as_secs_f64();
            let last = timing.steps as f64 - periods as f64;
            if !(k.is_finite() && k >= 0.0 && k.round() <= last) {
                anyhow::bail!(
                    "--stall-at {at} with --stall-periods {periods}: allowed {} to {} s (the \
                     stall ends before the horizon's last state)",
                    timing.t0.as_secs_f64(),
                    timing.t0.as_secs_f64() + last * timing.period.as_secs_f64()
                );
            }
            Some(Stall {
                first: k.round() as u64,
                periods,
            })
        }
        _ => None,
    };
    Ok(PlantProcessConfig {
        runtime: args.process.runtime(timing.period)?,
        start_timeout: Nanos::from_secs_f64(args.start_timeout),
        lead,
        input_delay,
        stall,
        // A replay runs in lock-step: every recorded state is answered, in order.
        lock_step: (args.lock_step || args.replay.is_some()).then_some(REPLAY_ANSWER_TIMEOUT),
    })
}

/// How long a replay (or a `--lock-step` run) waits for the answer to a state before it gives
/// up.
pub const REPLAY_ANSWER_TIMEOUT: Nanos = Nanos(5_000_000_000);

/// The plant process publishing the recorded states of `path` (`--replay`).
fn replay<const N: usize, const M: usize>(
    path: &std::path::Path,
    timing: &Timing,
    args: &PlantArgs,
    config: &PlantProcessConfig,
) -> anyhow::Result<PlantReport> {
    let file = std::fs::File::open(path)
        .map_err(|e| anyhow::anyhow!("--replay {}: {e}", path.display()))?;
    let mut plant = ReplayPlant::<N, M>::read_csv(std::io::BufReader::new(file))
        .map_err(|e| anyhow::anyhow!("--replay {}: {e}", path.display()))?;
    let steps = plant.steps().min(timing.steps);
    Ok(crate::run(
        &mut plant,
        loop_model::<M>(timing, args),
        steps as u64,
        config,
    )?)
}

fn loop_model<const M: usize>(timing: &Timing, args: &PlantArgs) -> PlantLoopModel<M> {
    PlantLoopModel {
        period: timing.period,
        input_timeout: timing.period.times(i64::from(args.input_timeout_periods)),
        safe_input: Vector::<M>::repeat(args.safe_input),
        input_bound: args.input_bound,
    }
}

fn run_model<Mo, const N: usize, const L: usize, const M: usize>(
    plant_model: Mo,
    spec: &PlantConfig,
    initial: (Vector<N>, Vector<N>),
    timing: &Timing,
    args: &PlantArgs,
    config: &PlantProcessConfig,
) -> anyhow::Result<PlantReport>
where
    Mo: Model<N, L, M>,
{
    let mut plant = SimulatedPlant::<Mo, N, L, M>::new(
        plant_model,
        spec,
        PlantState {
            t: timing.t0,
            q: initial.0,
            v: initial.1,
        },
    )
    .map_err(|e| anyhow::anyhow!("plant initial state: {e}"))?;
    Ok(crate::run(
        &mut plant,
        loop_model::<M>(timing, args),
        timing.steps as u64,
        config,
    )?)
}

/// `main` of the `funnelrt-plant` binary: exit 0 when the horizon was integrated, 1 otherwise.
pub fn main() -> std::process::ExitCode {
    main_with(&PlantArgs::parse())
}

/// The plant process with parsed arguments (`funnelrt plant` and the `funnelrt-plant`
/// binary): reports on stderr, exit 0 when the run completed.
pub fn main_with(args: &PlantArgs) -> std::process::ExitCode {
    match run(args) {
        Ok(report) => {
            eprintln!(
                "funnelrt-plant: {} ({} steps, {} with the safe input, {} late inputs, {} rejected)",
                report.end_reason,
                report.steps,
                report.safe_steps,
                report.late_inputs,
                report.rejected.values().sum::<u64>()
            );
            if report.completed {
                std::process::ExitCode::SUCCESS
            } else {
                std::process::ExitCode::FAILURE
            }
        }
        Err(e) => {
            eprintln!("funnelrt-plant: error: {e:#}");
            std::process::ExitCode::FAILURE
        }
    }
}
