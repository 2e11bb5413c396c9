//! Zero heap allocations per control cycle with a file model (issue 26): the ff+fb law step
//! and the plant step of `scenarios/b-mismatch-file.toml` (fivebar.xml), after warm-up, under
//! the counting global allocator (`funnelrt_shared::alloc_count`, per thread).

use std::path::PathBuf;
use std::sync::Arc;

use funnelrt_controller::ControlLaw;
use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::feedforward_law::{FeedforwardLaw, LookupPoint};
use funnelrt_controller::funnel::WithFeedforward;
use funnelrt_controller::funnel::setup::funnel_feedback;
use funnelrt_plant::initial::InitialStateOf;
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::scenario::{Scenario, System, rest_output};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::table::{Interpolation, TableSample};
use funnelrt_shared::time::Nanos;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn scenario() -> Scenario {
    Scenario::load(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch-file.toml"))
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn the_law_and_plant_steps_on_fivebar_xml_allocate_nothing() {
    let s = scenario();
    let table = Arc::new(
        generate(&s, &GeneratorOptions::default(), &mut |_| {})
            .unwrap()
            .table,
    );
    let System::Tree5 { model, plant, rest } = &s.system else {
        panic!("a (5, 2, 2) file model")
    };
    let reference = s.reference(rest_output(model, rest));
    let mut law = WithFeedforward {
        feedforward: FeedforwardLaw::<2>::new(
            table.clone(),
            s.control_period(),
            LookupPoint::Middle,
            Interpolation::Linear,
        )
        .unwrap(),
        feedback: funnel_feedback(&s, model, &reference, &table).unwrap(),
    };
    let (q, v) = InitialStateOf::initial_state(model, plant, rest, &s.plant.initial, None).unwrap();
    let mut sim = SimulatedPlant::new(
        plant.clone(),
        &PlantConfig::from_spec(&s.plant),
        PlantState { t: Nanos(0), q, v },
    )
    .unwrap();
    let period = Nanos::from_secs_f64(s.control_period());
    let mut meas = Measurement::<5, 2>::default();
    let mut cmd = Command::<2>::default();
    let mut row = TableSample::<5, 2, 2>::default();
    // Warm-up: one law step and one plant step.
    law.step(&meas, &mut cmd);
    sim.measure(&mut meas);
    sim.step(&cmd.u, period).unwrap();
    let steps = (table.len() as f64 * table.sample_period() / s.control_period()) as i64;

    // The law along the table's states (10 samples beyond either end), 0.1 mm off the output.
    let before = allocations();
    for k in -10..steps + 10 {
        let t = period.times(k);
        table.sample_at(t.as_secs_f64(), Interpolation::Linear, &mut row);
        meas.t = t;
        meas.q = row.q + Vector::<5>::repeat(1e-4 * (k as f64 * 0.01).sin());
        meas.v = row.v;
        model.output(&meas.q, &mut meas.y);
        meas.y.add_scalar_mut(1e-4);
        law.step(&meas, &mut cmd);
        std::hint::black_box(&cmd);
    }
    assert_eq!(
        allocations() - before,
        0,
        "heap allocations in the law steps"
    );

    // The plant through 1000 periods, its inputs from the law.
    let before = allocations();
    for _ in 0..1000 {
        sim.measure(&mut meas);
        law.step(&meas, &mut cmd);
        sim.step(&cmd.u, period).unwrap();
    }
    assert_eq!(
        allocations() - before,
        0,
        "heap allocations in the closed loop"
    );
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before, "the counter counts: {v:?}");
}
