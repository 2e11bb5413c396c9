//! `compute_*` rows: the per-cycle work of scenario B timed call by call with the project's own
//! library functions: the plant step (projected RK4 over one hold interval), the controller step
//! of the law the rows run, and the offline feedforward BVP solve.

use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_plant::Plant;
use funnelrt_shared::model::Vector;
use funnelrt_shared::signals::{Command, Measurement};

use crate::scenario_b::B;
use crate::stats::{self, Row};
use crate::sys;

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

/// Samples in B's horizon.
fn horizon_steps(b: &B) -> u32 {
    ((b.sc.horizon[1] - b.sc.horizon[0]) / b.sc.control_period()).round() as u32
}

/// The plant step of B over one control period (its scenario's substeps) plus its
/// measurement, `secs` seconds of it, restarting from the initial state at the horizon's end.
pub fn plant_step(b: &B, secs: f64) -> Result<Row, String> {
    let mut p = b.plant()?;
    let initial = b.initial()?;
    let hold = b.period();
    let u = Vector::<2>::new(0.01, -0.01);
    let mut meas = Measurement::default();
    let steps = horizon_steps(b);
    let mut k = 0u32;
    let row = time_calls("compute_plant_step_b", secs, 100, || {
        k += 1;
        if k.is_multiple_of(steps) {
            p.set_state(initial).map_err(|e| e.to_string())?;
        }
        p.step(&u, hold).map_err(|e| e.to_string())?;
        p.measure(&mut meas);
        Ok(())
    })?;
    Ok(row
        .with("substeps", b.sc.plant.substeps)
        .with("hold_ns", hold.0))
}

/// One step of B's law, in closed loop with the simulated plant over the whole horizon, run
/// `horizons` times with a fresh law each time: the states are those of a real run. Only the
/// law's step is timed (its setup, hundreds of ms, is not per cycle).
pub fn controller_step(b: &B, horizons: u32) -> Result<Row, String> {
    let hold = b.period();
    let (mut meas, mut cmd) = (Measurement::default(), Command::default());
    let mut hist = stats::histogram();
    for _ in 0..horizons {
        let mut law = b.law()?;
        let mut p = b.plant()?;
        for _ in 0..horizon_steps(b) {
            p.measure(&mut meas);
            let t0 = sys::now_ns();
            law.step(&meas, &mut cmd);
            stats::record(&mut hist, sys::now_ns() - t0);
            p.step(&cmd.u, hold).map_err(|e| e.to_string())?;
        }
    }
    Ok(Row::new("compute_controller_step_b", hist, sys::policy())
        .with("law", b.choice.name())
        .with("horizons", horizons))
}

/// The feedforward generator's BVP solve for B (stable inversion, default options), `calls`
/// times.
pub fn bvp(b: &B, calls: u64) -> Result<Row, String> {
    let opts = GeneratorOptions::default();
    let mut nodes = 0;
    let row = time_calls("compute_bvp_b", 0.0, calls, || {
        let g = generate(&b.sc, &opts, &mut |_| {}).map_err(|e| e.to_string())?;
        nodes = g.report.nodes;
        Ok(())
    })?;
    Ok(row.with("mesh_nodes", nodes))
}
