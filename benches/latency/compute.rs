//! `compute_*` rows: the per-cycle work of scenario B timed call by call with the project's own
//! library functions: the plant step (projected RK4 over one hold interval), the controller step
//! (the ff+fb law, when this build has it) and the offline feedforward BVP solve.

use funnelrt::controllers::{ControllerChoice, control_law};
use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::model::Vector;
use funnelrt_shared::scenario::{InitialState, Scenario, System, rest_output};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;

use crate::stats::{self, Row};
use crate::sys;

/// The scenario the compute rows run.
const SCENARIO: &str = "scenarios/b-nominal.toml";

/// Loads scenario B from the workspace root.
pub fn scenario() -> Result<Scenario, String> {
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(SCENARIO);
    Scenario::load(&path).map_err(|e| format!("{}: {e}", path.display()))
}

/// Times `f` call by call for `secs` seconds (at least `min_calls` calls) into a row.
fn time_calls(
    name: &str,
    secs: f64,
    min_calls: u64,
    mut f: impl FnMut() -> Result<(), String>,
) -> Result<Row, String> {
    let mut hist = stats::histogram();
    let end = sys::now_ns() + (secs * 1e9) as i64;
    let mut calls = 0u64;
    while calls < min_calls || sys::now_ns() < end {
        let t0 = sys::now_ns();
        f()?;
        stats::record(&mut hist, sys::now_ns() - t0);
        calls += 1;
    }
    Ok(Row::new(name, hist, sys::policy()))
}

/// The plant step of B over one control period (its scenario's substeps), `secs` seconds of it.
pub fn plant_step(sc: &Scenario, secs: f64) -> Result<Row, String> {
    let System::FiveBar { model, plant, rest } = &sc.system else {
        return Err(format!("{SCENARIO} is not a five-bar scenario"));
    };
    // At rest in the plant's geometry: the scenario starts on the feedforward's initial state,
    // which only a generated table supplies; the step costs the same from either.
    let (q, v) = fivebar_initial(model, plant, rest, &InitialState::Rest, None)
        .map_err(|e| e.to_string())?;
    let initial = PlantState {
        t: Nanos::ZERO,
        q,
        v,
    };
    let mut p = SimulatedPlant::new(*plant, &PlantConfig::from_spec(&sc.plant), initial)
        .map_err(|e| e.to_string())?;
    let hold = Nanos::from_secs_f64(sc.control_period());
    let u = Vector::<2>::new(0.01, -0.01);
    let mut meas = Measurement::default();
    let mut k = 0u32;
    let row = time_calls("compute_plant_step_b", secs, 100, || {
        // Restart from the initial state every second of plant time, so the state stays typical.
        k += 1;
        if k.is_multiple_of(1000) {
            p.set_state(initial).map_err(|e| e.to_string())?;
        }
        p.step(&u, hold).map_err(|e| e.to_string())?;
        p.measure(&mut meas);
        Ok(())
    })?;
    Ok(row
        .with("substeps", sc.plant.substeps)
        .with("hold_ns", hold.0))
}

/// The ff+fb controller step of B, when this build provides that law.
pub fn controller_step(sc: &Scenario, secs: f64) -> Result<Row, String> {
    let System::FiveBar { model, rest, .. } = &sc.system else {
        return Err(format!("{SCENARIO} is not a five-bar scenario"));
    };
    let reference = sc.reference(rest_output(model, rest));
    let ff = funnelrt::feedforward::FeedforwardOptions::default();
    let table = funnelrt::feedforward::table_for_run(sc, &ff).map_err(|e| e.to_string())?;
    let mut law = control_law(
        ControllerChoice::FfFb,
        sc,
        model,
        &reference,
        Some(&table),
        &ff,
    )
    .map_err(|e| e.to_string())?;
    let mut meas = Measurement::<5, 2> {
        q: *rest,
        y: rest_output(model, rest),
        ..Default::default()
    };
    let mut cmd = Command::default();
    let period = Nanos::from_secs_f64(sc.control_period());
    let samples = ((sc.horizon[1] - sc.horizon[0]) / sc.control_period()) as i64;
    let t0 = Nanos::from_secs_f64(sc.horizon[0]);
    let mut k = 0i64;
    time_calls("compute_controller_step_b", secs, 100, || {
        meas.t = t0 + period.times(k % samples.max(1));
        k += 1;
        law.step(&meas, &mut cmd);
        Ok(())
    })
}

/// The feedforward generator's BVP solve for B (stable inversion, default options), `calls`
/// times.
pub fn bvp(sc: &Scenario, calls: u64) -> Result<Row, String> {
    let opts = GeneratorOptions::default();
    let mut nodes = 0;
    let row = time_calls("compute_bvp_b", 0.0, calls, || {
        let g = generate(sc, &opts, &mut |_| {}).map_err(|e| e.to_string())?;
        nodes = g.report.nodes;
        Ok(())
    })?;
    Ok(row.with("mesh_nodes", nodes))
}
