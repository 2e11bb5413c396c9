//! Zero heap allocations per plant step: a counting global allocator around the real step,
//! measure and truth calls of the B-mismatch plant (disturbance, noise, substeps), after one
//! warm-up step. The count is per thread
//! (`funnelrt_shared::alloc_count`).

use std::path::PathBuf;

use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_shared::model::Vector;
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::signals::Measurement;
use funnelrt_shared::time::Nanos;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn a_plant_step_with_measurement_allocates_nothing_after_warm_up() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/b-mismatch.toml");
    let s = Scenario::load(path).unwrap();
    let System::FiveBar { model, plant, rest } = s.system.clone() else {
        panic!("five-bar")
    };
    let (q, v) = fivebar_initial(&model, &plant, &rest, &s.plant.initial, None).unwrap();
    let mut config = PlantConfig::from_spec(&s.plant);
    config.substeps = 4;
    let mut plant = SimulatedPlant::new(
        plant,
        &config,
        PlantState {
            t: Nanos::from_secs_f64(1.4),
            q,
            v,
        },
    )
    .unwrap();
    let period = Nanos(1_000_000);
    let mut meas = Measurement::<5, 2>::default();
    let u = Vector::<2>::new(0.01, -0.01);
    plant.measure(&mut meas);
    plant.step(&u, period).unwrap();

    let before = allocations();
    let mut checksum = 0.0;
    // 200 periods across the disturbance's switch-on at 1.5 s.
    for _ in 0..200 {
        plant.measure(&mut meas);
        let truth = plant.truth();
        plant.step(&u, period).unwrap();
        checksum += meas.y[0] + truth.g_norm;
    }
    let counted = allocations() - before;
    assert!(checksum.is_finite());
    assert_eq!(counted, 0, "heap allocations in 200 plant periods");
    // The counter does count: a Vec allocates.
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before, "{v:?}");
}
