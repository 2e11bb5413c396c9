//! The in-process loop (measure → law → record → step) allocates nothing once set up: a
//! counting global allocator around `run_loop` with a preallocated recording. The count is per
//! thread (`funnelrt_shared::alloc_count`).

use std::path::PathBuf;

use funnelrt::record::Recording;
use funnelrt::simulate::run_loop;
use funnelrt_controller::ZeroInput;
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_shared::scenario::{Scenario, System, rest_output};
use funnelrt_shared::timing::Timing;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn the_simulation_loop_allocates_nothing_once_set_up() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml");
    let s = Scenario::load(path).unwrap();
    let System::FiveBar { model, plant, rest } = s.system.clone() else {
        panic!("five-bar")
    };
    let (q, v) = fivebar_initial(&model, &plant, &rest, &s.plant.initial, None).unwrap();
    let timing = Timing::of(&s);
    let mut plant = SimulatedPlant::new(
        plant,
        &PlantConfig::from_spec(&s.plant),
        PlantState { t: timing.t0, q, v },
    )
    .unwrap();
    let reference = s.reference(rest_output(&model, &rest));
    let mut rec = Recording::<5, 2>::with_capacity(timing.samples());

    let before = allocations();
    let outcome = run_loop(
        &mut plant,
        &mut ZeroInput,
        &reference,
        &s.funnel,
        &timing,
        &mut rec,
    );
    let counted = allocations() - before;
    assert!(outcome.is_ok());
    assert_eq!(rec.rows(), 3001);
    assert_eq!(counted, 0, "heap allocations in a 3001-sample run");
    // The counter does count on this thread: a Vec allocates.
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before, "{v:?}");
}
