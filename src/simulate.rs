//! The in-process simulation: plant and control law in one loop at the control rate, as fast as
//! the machine goes, recorded to `run.csv`, `summary.json` and `plot.svg`.
//!
//! Timing (`docs/benchmark-systems.md`, "Conventions of every run"): samples at
//! t_k = t0 + k·T (integer ns); at each sample the plant is measured, the law computes u, and
//! the plant integrates
//! [t_k, t_k + T) with u held (zero-order hold, with the scenario's substeps).

use std::path::{Path, PathBuf};
use std::sync::Arc;

use funnelrt_controller::ControlLaw;
use funnelrt_plant::initial::{InitialStateError, InitialStateOf};
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant, StepError};
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::reference::Reference;
use funnelrt_shared::scenario::{InitialState, Scenario, rest_output};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::table::FeedforwardTable;
use funnelrt_shared::timing::Timing;
use funnelrt_shared::with_system;

use crate::plot;
use crate::record::{Recording, RunMeta, Sample, SampleSink, Summary};
use funnelrt_controller::choice::{ControllerChoice, ControllerError, control_law};
use funnelrt_controller::run_table::{FeedforwardOptions, FeedforwardSetupError, table_for_run};

/// Why a simulation did not complete.
#[derive(Debug, thiserror::Error)]
pub enum SimError {
    /// The controller could not be set up.
    #[error(transparent)]
    Controller(#[from] ControllerError),
    /// The initial state could not be formed.
    #[error(transparent)]
    Initial(#[from] InitialStateError),
    /// The feedforward table could not be read or generated.
    #[error(transparent)]
    Feedforward(#[from] FeedforwardSetupError),
    /// The initial state is not finite or cannot be projected onto the plant's constraints.
    #[error("plant initial state: {0}")]
    PlantSetup(StepError),
    /// The plant failed during the run; the recording up to that sample was written to `dir`.
    #[error("plant step at t = {t} s failed: {error} (recording up to this sample in {})", dir.display())]
    Run {
        /// Sample time of the failed step (s).
        t: f64,
        /// What the plant reported.
        error: StepError,
        /// Where the partial recording is.
        dir: PathBuf,
        /// The summary of what was recorded.
        summary: Box<Summary>,
    },
    /// An output file could not be written.
    #[error("cannot write {}: {source}", path.display())]
    Output {
        /// The file or directory.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
}

/// The loop: measure → law → record → step, for every sample of `timing`. Stops at the first
/// plant failure, returning its sample time and status; the samples so far stay in `rec` (a
/// [`Recording`] for `simulate`, the running figures of a draw for `sweep`).
///
/// # Allocation
/// None, provided `rec` takes samples without allocating (a [`Recording`] made with room for
/// `timing.samples()` rows) and the law and plant are allocation-free.
pub fn run_loop<const N: usize, const M: usize>(
    plant: &mut dyn Plant<N, M>,
    law: &mut dyn ControlLaw<N, M>,
    reference: &Reference<M>,
    funnel: &funnelrt_shared::funnel::ExponentialFunnel,
    timing: &Timing,
    rec: &mut impl SampleSink<N, M>,
) -> Result<(), (f64, StepError)> {
    let mut meas = Measurement::<N, M>::default();
    let mut command = Command::<M>::default();
    for k in 0..=timing.steps {
        let t = timing.t0 + timing.period.times(k as i64);
        let ts = t.as_secs_f64();
        plant.measure(&mut meas);
        law.step(&meas, &mut command);
        let truth = plant.truth();
        let state = *plant.state();
        let y_ref = reference.evaluate(ts)[0];
        rec.push_sample(&Sample {
            t: ts,
            q: &state.q,
            v: &state.v,
            command: &command,
            y: &truth.y,
            y_ref: &y_ref,
            funnel: funnel.radius(ts),
            g_norm: truth.g_norm,
            gv_norm: truth.gv_norm,
        });
        if k < timing.steps {
            plant
                .step(&command.u, timing.period)
                .map_err(|error| (ts, error))?;
        }
    }
    Ok(())
}

/// Runs `law` against `plant` over the scenario's horizon and writes `run.csv`, `summary.json`
/// and `plot.svg` into `out_dir` (created if missing) — also when the run fails midway, in
/// which case the error carries the summary of what was recorded.
pub fn run_and_record<const N: usize, const M: usize>(
    scenario: &Scenario,
    plant: &mut dyn Plant<N, M>,
    law: &mut dyn ControlLaw<N, M>,
    reference: &Reference<M>,
    controller: &str,
    out_dir: &Path,
) -> Result<Summary, SimError> {
    let timing = Timing::of(scenario);
    std::fs::create_dir_all(out_dir).map_err(|source| SimError::Output {
        path: out_dir.to_owned(),
        source,
    })?;
    let mut rec = Recording::<N, M>::with_capacity(timing.samples());
    let outcome = run_loop(plant, law, reference, &scenario.funnel, &timing, &mut rec);
    let meta = RunMeta {
        scenario: scenario.name.clone(),
        controller: controller.to_owned(),
        rate_hz: scenario.control.rate_hz,
    };
    let mut summary = rec.summary(&meta, 0);
    summary.first_breach = law.first_breach();
    summary.certificate = law.certificate();
    if let Err((t, error)) = &outcome {
        summary.completed = false;
        summary.error = Some(format!("plant step at t = {t} s failed: {error}"));
    }
    let written = rec
        .write_csv_file(out_dir)
        .map_err(|source| (out_dir.join("run.csv"), source))
        .and_then(|()| {
            summary
                .write_file(out_dir)
                .map_err(|source| (out_dir.join("summary.json"), source))
        })
        .and_then(|()| {
            plot::write_svg(
                &rec,
                &meta,
                &plot::Marks::default(),
                &out_dir.join("plot.svg"),
            )
            .map_err(|source| (out_dir.join("plot.svg"), source))
        });
    if let Err((path, source)) = written {
        return Err(SimError::Output { path, source });
    }
    match outcome {
        Ok(()) => Ok(summary),
        Err((t, error)) => Err(SimError::Run {
            t,
            error,
            dir: out_dir.to_owned(),
            summary: Box::new(summary),
        }),
    }
}

/// Simulates one model: builds the reference from the NOMINAL model's rest output, the law from
/// `choice`, the plant from the TRUE `plant_model` and `initial` (q, v), then runs and records.
#[allow(clippy::too_many_arguments)]
pub fn simulate<Mo, const N: usize, const L: usize, const M: usize>(
    scenario: &Scenario,
    model: &Mo,
    plant_model: Mo,
    rest: &Vector<N>,
    initial: (Vector<N>, Vector<N>),
    choice: ControllerChoice,
    feedforward: Option<&Arc<FeedforwardTable>>,
    ff_options: &FeedforwardOptions,
    out_dir: &Path,
) -> Result<Summary, SimError>
where
    Mo: Model<N, L, M>
        + funnelrt_controller::funnel::setup::InternalModel<N>
        + Clone
        + Send
        + Sync
        + 'static,
{
    let reference = scenario.reference(rest_output(model, rest));
    let mut law = control_law(choice, scenario, model, &reference, feedforward, ff_options)?;
    let timing = Timing::of(scenario);
    let mut plant = SimulatedPlant::new(
        plant_model,
        &PlantConfig::from_spec(&scenario.plant),
        PlantState {
            t: timing.t0,
            q: initial.0,
            v: initial.1,
        },
    )
    .map_err(SimError::PlantSetup)?;
    run_and_record(
        scenario,
        &mut plant,
        law.as_mut(),
        &reference,
        choice.name(),
        out_dir,
    )
}

/// The default output directory `out/<scenario name>-<controller>`.
pub fn default_out_dir(scenario: &Scenario, choice: ControllerChoice) -> PathBuf {
    PathBuf::from("out").join(format!("{}-{}", scenario.name, choice.name()))
}

/// Simulates a scenario with the chosen controller and the default feedforward options (table
/// generated in memory when needed, read at the middle of each hold interval).
pub fn simulate_scenario(
    scenario: &Scenario,
    choice: ControllerChoice,
    out_dir: &Path,
) -> Result<Summary, SimError> {
    simulate_scenario_with(scenario, choice, &FeedforwardOptions::default(), out_dir)
}

/// Simulates a scenario with the chosen controller: the one dispatch from the scenario's
/// [`System`] to the generic [`simulate`]. The feedforward table is set up (read or generated)
/// when the controller replays it or the plant starts from its initial state.
pub fn simulate_scenario_with(
    scenario: &Scenario,
    choice: ControllerChoice,
    ff_options: &FeedforwardOptions,
    out_dir: &Path,
) -> Result<Summary, SimError> {
    let needs_table = choice.needs_table() || scenario.plant.initial == InitialState::Feedforward;
    let table = if needs_table {
        Some(table_for_run(scenario, ff_options)?)
    } else {
        None
    };
    let ff = table.as_ref();
    let result = with_system!(&scenario.system, |model, plant, rest| {
        let initial = InitialStateOf::initial_state(
            model,
            plant,
            rest,
            &scenario.plant.initial,
            ff.map(|t| t.initial_state()),
        )?;
        #[allow(clippy::clone_on_copy)] // the built-in models are Copy, the file models not
        let plant = plant.clone();
        simulate(
            scenario, model, plant, rest, initial, choice, ff, ff_options, out_dir,
        )
    });
    let funnel = matches!(choice, ControllerChoice::Fb | ControllerChoice::FfFb);
    let coverage = match (&table, funnel) {
        (Some(t), true) => crate::coverage::scenario_coverage(scenario, t).unwrap_or_else(|e| {
            eprintln!("funnelrt: plant coverage not estimated: {e}");
            None
        }),
        _ => None,
    };
    // The minimum-phase law's certificate (that law has no plant coverage).
    let minimum_phase = match (&table, funnel) {
        (Some(t), true) => crate::coverage::minimum_phase_verdict(scenario, t),
        _ => None,
    };
    let Some(t) = table
        .as_ref()
        .filter(|_| coverage.is_some() || minimum_phase.is_some())
    else {
        return result;
    };
    if let Some(coverage) = &coverage {
        eprintln!("funnelrt: {}", crate::coverage::describe(coverage));
    }
    let mut result = result;
    let summary = match &mut result {
        Ok(summary) => summary,
        Err(SimError::Run { summary, .. }) => summary.as_mut(),
        Err(_) => return result,
    };
    let with_ff = matches!(choice, ControllerChoice::FfFb);
    let verdicts = (coverage.as_ref(), minimum_phase.as_ref());
    crate::coverage::certify(scenario, t, verdicts, with_ff, summary, "funnelrt");
    summary
        .write_file(out_dir)
        .map_err(|source| SimError::Output {
            path: out_dir.join("summary.json"),
            source,
        })?;
    result
}
