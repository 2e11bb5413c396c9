//! `cargo bench --bench controller_step`: the cost of one controller step, next to one plant
//! step of the same model in the same run.
//!
//! Criterion times, on B-mismatch: the ff+fb step (table lookup of u_ff at t_k + T/2, the
//! new-output schedule lookup, the momentum chart at the measured state (M(q), h'(q), η2' and
//! its rate along the model's accelerations), the observers, the funnel chain and the 2×2
//! decoupling), the fb step alone, and one control period of the B-mismatch plant
//! (projected RK4, disturbance, noise, measurement); on A1 the minimum-phase step. The
//! measurements cycle through the reference states of the table (offset, so that the law
//! computes a non-trivial u_fb), so every step reads a different part of the tables. The
//! ff+fb and fb steps again on B-mismatch-file, the model read from mechanisms/fivebar.xml.

use std::hint::black_box;
use std::path::PathBuf;
use std::sync::Arc;

use criterion::Criterion;
use funnelrt_controller::ControlLaw;
use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::feedforward_law::{FeedforwardLaw, LookupPoint};
use funnelrt_controller::funnel::WithFeedforward;
use funnelrt_controller::funnel::setup::{InternalModel, funnel_feedback};
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::scenario::{Scenario, System, rest_output};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::table::{FeedforwardTable, Interpolation, TableSample};
use funnelrt_shared::time::Nanos;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}.toml"));
    Scenario::load(path).unwrap_or_else(|e| panic!("{e}"))
}

/// 3000 measurements along the table's reference state, output offset by 0.5 mm.
fn measurements<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    table: &FeedforwardTable,
    period: f64,
) -> Vec<Measurement<N, M>> {
    let mut row = TableSample::<N, M, 2>::default();
    (0..3000)
        .map(|k| {
            let t = Nanos::from_secs_f64(period).times(k);
            table.sample_at(t.as_secs_f64(), Interpolation::Linear, &mut row);
            let mut y = Vector::<M>::zeros();
            model.output(&row.q, &mut y);
            Measurement {
                t,
                q: row.q,
                v: row.v,
                y: y.add_scalar(5e-4),
            }
        })
        .collect()
}

fn bench_law<const N: usize, const M: usize>(
    c: &mut Criterion,
    name: &str,
    law: &mut dyn ControlLaw<N, M>,
    meas: &[Measurement<N, M>],
) {
    let mut out = Command::<M>::default();
    let mut k = 0;
    c.bench_function(name, |b| {
        b.iter(|| {
            law.step(black_box(&meas[k]), &mut out);
            k = (k + 1) % meas.len();
            black_box(&out);
        })
    });
}

fn benches(c: &mut Criterion) {
    let s = scenario("b-mismatch");
    let table = Arc::new(
        generate(&s, &GeneratorOptions::default(), &mut |_| {})
            .unwrap()
            .table,
    );
    let System::FiveBar { model, plant, rest } = &s.system else {
        panic!("five-bar")
    };
    bench_five_joint_laws(
        c,
        &s,
        model,
        rest,
        &table,
        [
            "B ff+fb controller step (non-minimum-phase law)",
            "B fb controller step",
        ],
    );

    let (q, v) = fivebar_initial(model, plant, rest, &s.plant.initial, None).unwrap();
    let mut sim = SimulatedPlant::new(
        *plant,
        &PlantConfig::from_spec(&s.plant),
        PlantState {
            t: Nanos::ZERO,
            q,
            v,
        },
    )
    .unwrap();
    let u = Vector::<2>::new(0.01, -0.01);
    let mut m = Measurement::<5, 2>::default();
    // Open loop under a constant input the linkage drifts towards a configuration where the
    // projection no longer converges: restart from the initial state every simulated second
    // (one clone per 1000 periods, a negligible share of the figure).
    let fresh = sim.clone();
    let mut periods = 0u32;
    c.bench_function("B-mismatch plant control period (for comparison)", |b| {
        b.iter(|| {
            periods += 1;
            if periods == 1000 {
                periods = 0;
                sim = fresh.clone();
            }
            sim.step(black_box(&u), Nanos(1_000_000)).unwrap();
            sim.measure(&mut m);
            black_box(&m);
        })
    });

    let a1 = scenario("a1");
    let table = generate(&a1, &GeneratorOptions::default(), &mut |_| {})
        .unwrap()
        .table;
    let System::Car { model, .. } = &a1.system else {
        panic!("car")
    };
    let reference = a1.reference(rest_output(model, &Vector::<2>::zeros()));
    let meas = measurements(model, &table, a1.control_period());
    let mut mp = funnel_feedback(&a1, model, &reference, &table).unwrap();
    bench_law(
        c,
        "A1 fb controller step (minimum-phase law)",
        &mut mp,
        &meas,
    );
}

/// The same ff+fb and fb steps on B-mismatch-file: the law set up on the model read from
/// mechanisms/fivebar.xml (the tree model, `docs/mechanisms.md`), next to the built-in rows
/// above (goal: within 1.5x of them).
fn file_benches(c: &mut Criterion) {
    let s = scenario("b-mismatch-file");
    let table = Arc::new(
        generate(&s, &GeneratorOptions::default(), &mut |_| {})
            .unwrap()
            .table,
    );
    let System::Tree5 { model, rest, .. } = &s.system else {
        panic!("b-mismatch-file.toml reads a five-joint file")
    };
    bench_five_joint_laws(
        c,
        &s,
        model,
        rest,
        &table,
        [
            "B-file ff+fb controller step (fivebar.xml, non-minimum-phase law)",
            "B-file fb controller step (fivebar.xml)",
        ],
    );
}

/// The ff+fb and fb steps of a five-joint scenario's non-minimum-phase law, benched under
/// `names` on 3000 measurements along the feedforward: the built-in five-bar and the same
/// mechanism read from its file share it.
fn bench_five_joint_laws<Mo>(
    c: &mut Criterion,
    s: &Scenario,
    model: &Mo,
    rest: &Vector<5>,
    table: &Arc<FeedforwardTable>,
    names: [&str; 2],
) where
    Mo: Model<5, 2, 2> + InternalModel<5> + Clone,
{
    let reference = s.reference(rest_output(model, rest));
    let meas = measurements(model, table, s.control_period());
    let ff = FeedforwardLaw::<2>::new(
        table.clone(),
        s.control_period(),
        LookupPoint::Middle,
        Interpolation::Linear,
    )
    .unwrap();
    let mut both = WithFeedforward {
        feedforward: ff,
        feedback: funnel_feedback(s, model, &reference, table).unwrap(),
    };
    bench_law(c, names[0], &mut both, &meas);
    let mut fb = funnel_feedback(s, model, &reference, table).unwrap();
    bench_law(c, names[1], &mut fb, &meas);
}

fn main() {
    let mut c = Criterion::default().configure_from_args();
    benches(&mut c);
    file_benches(&mut c);
    c.final_summary();
}
