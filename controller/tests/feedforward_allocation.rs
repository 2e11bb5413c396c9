//! The table lookups allocate nothing: the feedforward law's step and the full-row lookup the
//! feedback uses, over every sample of B-nominal (inside and outside the table), under a
//! counting global allocator (`funnelrt_shared::alloc_count`, per thread).

use std::path::PathBuf;
use std::sync::Arc;

use funnelrt_controller::ControlLaw;
use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::feedforward_law::{FeedforwardLaw, LookupPoint};
use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_shared::scenario::Scenario;
use funnelrt_shared::signals::{Command, ControlStatus, Measurement};
use funnelrt_shared::table::{Interpolation, TableSample};
use funnelrt_shared::time::Nanos;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

#[test]
fn feedforward_lookups_allocate_nothing_once_set_up() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/b-nominal.toml");
    let s = Scenario::load(path).unwrap();
    let table = Arc::new(
        generate(&s, &GeneratorOptions::default(), &mut |_| {})
            .unwrap()
            .table,
    );
    let period = s.control_period();
    let mut laws = [
        FeedforwardLaw::<2>::new(
            table.clone(),
            period,
            LookupPoint::Middle,
            Interpolation::Linear,
        )
        .unwrap(),
        FeedforwardLaw::<2>::new(
            table.clone(),
            period,
            LookupPoint::Start,
            Interpolation::Cubic,
        )
        .unwrap(),
    ];
    let mut meas = Measurement::<5, 2>::default();
    let mut cmd = Command::<2>::default();
    let mut row = TableSample::<5, 2, 2>::default();
    let mut outside = 0;
    let before = allocations();
    for k in -10..3011_i64 {
        meas.t = Nanos::from_secs_f64(period).times(k);
        for law in laws.iter_mut() {
            law.step(&meas, &mut cmd);
            if cmd.status.contains(ControlStatus::OUTSIDE_TABLE) {
                outside += 1;
            }
        }
        let t = meas.t.as_secs_f64() + 0.3 * period;
        table.sample_at(t, Interpolation::Cubic, &mut row);
    }
    let counted = allocations() - before;
    assert_eq!(counted, 0, "heap allocations in 3021 lookups");
    assert!(
        outside > 0,
        "times outside the table were looked up and flagged"
    );
    let v = std::hint::black_box(vec![1u8; 16]);
    assert!(allocations() > before, "the counter counts: {v:?}");
}
