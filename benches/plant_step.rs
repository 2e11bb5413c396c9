//! `cargo bench --bench plant_step`: the cost of one plant step, and the real-time factor it
//! implies at the default control period (1 ms).
//!
//! Criterion times one integrator step of B (projected RK4, h = 1 ms), one control period of
//! the B-mismatch plant (disturbance and noise, default substeps = 1, and 4 substeps for
//! comparison, with measurement), one control period of the A2-mismatch plant from rest, and
//! one of the B-mismatch-file plant (the model read from mechanisms/fivebar.xml).
//! Criterion keeps baselines
//! (`-- --save-baseline before`, then `-- --baseline before`), so a later change can be compared
//! against this one. After the timings the bench runs the whole in-process loop of B-mismatch
//! (3 s, recording included) and prints the real-time factors side by side.

use std::hint::black_box;
use std::path::PathBuf;
use std::time::{Duration, Instant};

use criterion::{BatchSize, Criterion};
use funnelrt::record::Recording;
use funnelrt::simulate::run_loop;
use funnelrt_controller::ZeroInput;
use funnelrt_plant::initial::{InitialStateOf, car_initial, fivebar_initial};
use funnelrt_plant::{Plant, PlantConfig, PlantState, ProjectedRk4, SimulatedPlant};
use funnelrt_shared::model::Vector;
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::scenario::{InitialState, Scenario, System, rest_output};
use funnelrt_shared::signals::Measurement;
use funnelrt_shared::time::Nanos;
use funnelrt_shared::timing::Timing;

const PERIOD: Nanos = Nanos(1_000_000);

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}.toml"));
    Scenario::load(path).unwrap_or_else(|e| panic!("{e}"))
}

/// The B-mismatch plant at its initial state, set moving (consistent velocities ≈ 1 rad/s).
fn fivebar_plant(substeps: u32) -> SimulatedPlant<FiveBar, 5, 2, 2> {
    let s = scenario("b-mismatch");
    let System::FiveBar { model, plant, rest } = s.system.clone() else {
        panic!("five-bar")
    };
    let (q, _) = fivebar_initial(&model, &plant, &rest, &s.plant.initial, None).unwrap();
    let mut config = PlantConfig::from_spec(&s.plant);
    config.substeps = substeps;
    let v = Vector::<5>::from([1.2, -0.8, 0.0, 0.0, 2.0]);
    SimulatedPlant::new(
        plant,
        &config,
        PlantState {
            t: Nanos::ZERO,
            q,
            v,
        },
    )
    .unwrap()
}

fn per_period_seconds(mut f: impl FnMut(), periods: u32) -> f64 {
    let start = Instant::now();
    for _ in 0..periods {
        f();
    }
    start.elapsed().as_secs_f64() / f64::from(periods)
}

fn benches(c: &mut Criterion) {
    let u = Vector::<2>::new(0.01, -0.01);
    {
        let plant = fivebar_plant(1);
        let (q0, v0) = (plant.state().q, plant.state().v);
        let model = *plant.model();
        let rk = ProjectedRk4::default();
        c.bench_function("B integrator step (projected RK4, h = 1 ms)", |b| {
            b.iter(|| {
                let (mut q, mut v) = (q0, v0);
                rk.step(
                    &model,
                    &mut q,
                    &mut v,
                    black_box(&u),
                    &Vector::zeros(),
                    1e-3,
                )
                .unwrap();
                black_box((q, v))
            })
        });
    }
    for substeps in [1, 4] {
        let plant = fivebar_plant(substeps);
        bench_plant_period(
            c,
            &format!("B plant period 1 ms, {substeps} substep(s), measure + step"),
            &plant,
            &u,
        );
    }
    let s = scenario("a2-mismatch");
    let System::Car { plant, .. } = s.system else {
        panic!("car")
    };
    // A2-mismatch starts at the feedforward table's initial state, which this bench does not
    // generate: the car starts at rest instead (the cost of a period does not depend on it).
    let (q, v) = car_initial(&InitialState::Rest, None).unwrap();
    let car = SimulatedPlant::new(
        plant,
        &PlantConfig::from_spec(&s.plant),
        PlantState {
            t: Nanos::ZERO,
            q,
            v,
        },
    )
    .unwrap();
    c.bench_function("A plant period 1 ms, 1 substep, measure + step", |b| {
        b.iter_batched_ref(
            || (car.clone(), Measurement::<2, 1>::default()),
            |(p, m)| {
                p.measure(m);
                p.step(black_box(&Vector::<1>::new(0.5)), PERIOD).unwrap();
            },
            BatchSize::SmallInput,
        )
    });
}

/// Real-time factors: control period / wall time per period, for the plant alone and for the
/// whole in-process loop (plant, zero law, recording) of B-mismatch.
fn real_time_factors() {
    let u = Vector::<2>::new(0.01, -0.01);
    let mut m = Measurement::<5, 2>::default();
    let mut rows = Vec::new();
    for substeps in [1, 4] {
        let mut plant = fivebar_plant(substeps);
        let start = plant.clone();
        let mut k = 0;
        let secs = per_period_seconds(
            || {
                if k % 2000 == 0 {
                    plant = start.clone();
                }
                k += 1;
                plant.measure(&mut m);
                plant.step(&u, PERIOD).unwrap();
            },
            20_000,
        );
        rows.push((format!("B plant, {substeps} substep(s)"), secs));
    }
    let s = scenario("b-mismatch");
    let System::FiveBar { model, plant, rest } = s.system.clone() else {
        panic!("five-bar")
    };
    let (q, v) = fivebar_initial(&model, &plant, &rest, &s.plant.initial, None).unwrap();
    let timing = Timing::of(&s);
    let reference = s.reference(rest_output(&model, &rest));
    let runs = 5;
    let mut total = Duration::ZERO;
    for _ in 0..runs {
        let mut p = SimulatedPlant::new(
            plant,
            &PlantConfig::from_spec(&s.plant),
            PlantState { t: timing.t0, q, v },
        )
        .unwrap();
        let mut rec = Recording::<5, 2>::with_capacity(timing.samples());
        let start = Instant::now();
        run_loop(
            &mut p,
            &mut ZeroInput,
            &reference,
            &s.funnel,
            &timing,
            &mut rec,
        )
        .unwrap();
        total += start.elapsed();
        black_box(rec.rows());
    }
    let secs = total.as_secs_f64() / (runs * timing.steps) as f64;
    rows.push(("B-mismatch in-process loop (none)".to_owned(), secs));
    println!("\nreal-time factor at T = 1 ms (period / wall time per period):");
    for (name, secs) in rows {
        println!(
            "  {name:<40} {:>8.2} us/period   RT factor {:>7.0}",
            secs * 1e6,
            PERIOD.as_secs_f64() / secs
        );
    }
}

/// One control period of the B-mismatch-file plant (the model read from
/// mechanisms/fivebar.xml, the tree model), set moving as the built-in row's, next to it
/// (goal: within 1.5x of the built-in B plant period).
fn file_benches(c: &mut Criterion) {
    let s = scenario("b-mismatch-file");
    let System::Tree5 { model, plant, rest } = s.system.clone() else {
        panic!("b-mismatch-file.toml reads a five-joint file")
    };
    let (q, v) =
        InitialStateOf::initial_state(&model, &plant, &rest, &s.plant.initial, None).unwrap();
    let mut plant = SimulatedPlant::new(
        plant,
        &PlantConfig::from_spec(&s.plant),
        PlantState {
            t: Nanos::ZERO,
            q,
            v,
        },
    )
    .unwrap();
    // Set moving along the loop: 20 periods under a larger input give velocities that
    // satisfy the constraints (the built-in row's are set by hand in its own coordinates).
    for _ in 0..20 {
        plant.step(&Vector::<2>::new(0.05, -0.05), PERIOD).unwrap();
    }
    let u = Vector::<2>::new(0.01, -0.01);
    bench_plant_period(
        c,
        "B-file plant period 1 ms, 1 substep(s), measure + step (fivebar.xml)",
        &plant,
        &u,
    );
}

/// One control period of a five-joint plant, measure then step with `u` held, from a fresh
/// clone of `plant` each iteration (the built-in five-bar and the same mechanism from its file).
fn bench_plant_period<P: Plant<5, 2> + Clone>(
    c: &mut Criterion,
    name: &str,
    plant: &P,
    u: &Vector<2>,
) {
    c.bench_function(name, |b| {
        b.iter_batched_ref(
            || (plant.clone(), Measurement::<5, 2>::default()),
            |(p, m)| {
                p.measure(m);
                p.step(black_box(u), PERIOD).unwrap();
            },
            BatchSize::SmallInput,
        )
    });
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    benches(&mut c);
    file_benches(&mut c);
    c.final_summary();
    real_time_factors();
}
