//! A planned start allocates nothing (`docs/funnel-feedback.md` §5d): B-mismatch without the
//! adaptive bias, started at rest with the tip 10 mm (0.5 ε0) off along y, where the first
//! sample's levels do not fit the prescribed level funnels and the law plans its start from the
//! measurement. The first sample's search (the probe step, up to six splits of `PLAN_SPLITS`,
//! each a bounded grid of plan durations, and the step on the chosen plan) and every later cycle
//! of the in-process loop (plant step, law step with the plan's offset in force, recording)
//! are counted under the counting global allocator (`funnelrt_shared::alloc_count`, per
//! thread).

use std::path::PathBuf;

use funnelrt::record::Recording;
use funnelrt::simulate::run_loop;
use funnelrt_controller::ControlLaw;
use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::funnel::setup::funnel_feedback;
use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_shared::scenario::{Scenario, System, rest_output};
use funnelrt_shared::signals::{Command, Measurement};

mod common;

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// A law wrapped so that the heap allocations of each of its steps are counted: the first step
/// (the planned start's search) apart from the largest of all later ones.
struct CountedSteps<L> {
    law: L,
    steps: usize,
    first: usize,
    worst_later: usize,
}

impl<L: ControlLaw<N, M>, const N: usize, const M: usize> ControlLaw<N, M> for CountedSteps<L> {
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        let before = allocations();
        self.law.step(meas, out);
        let counted = allocations() - before;
        if self.steps == 0 {
            self.first = counted;
        } else {
            self.worst_later = self.worst_later.max(counted);
        }
        self.steps += 1;
    }
}

#[test]
fn a_start_planned_from_the_measurement_allocates_nothing_at_its_search_or_after() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let filed = "initial = { kind = \"tip-offset\", tip_offset = [0.001, 0.0] }";
    assert!(text.contains(filed), "b-mismatch.toml has no `{filed}`");
    let mut s = Scenario::parse(
        &text.replacen(
            filed,
            "initial = { kind = \"tip-offset\", tip_offset = [0.0, 0.01] }",
            1,
        ),
        &path,
    )
    .unwrap();
    s.control.adaptive_bias = None;
    let System::FiveBar { model, rest, .. } = &s.system else {
        panic!("five-bar")
    };
    let table = generate(&s, &GeneratorOptions::default(), &mut |_| {})
        .unwrap()
        .table;
    let reference = s.reference(rest_output(model, rest));
    let law = funnel_feedback(&s, model, &reference, &table).unwrap();
    let mut law = CountedSteps {
        law,
        steps: 0,
        first: usize::MAX,
        worst_later: 0,
    };
    let (mut plant, timing) = common::fivebar_plant_at_start(&s);
    let mut rec = Recording::<5, 2>::with_capacity(timing.steps + 1);
    let before = allocations();
    let outcome = run_loop(
        &mut plant, &mut law, &reference, &s.funnel, &timing, &mut rec,
    );
    let whole_loop = allocations() - before;
    assert!(outcome.is_ok());
    assert_eq!(law.steps, timing.steps + 1);
    let certificate = law
        .law
        .certificate()
        .expect("a funnel law has a certificate");
    let initial = &certificate["initial"];
    assert!(
        initial["plan"].is_object() && initial["holds"].as_bool() == Some(true),
        "the 10 mm start along y is not planned: {initial}"
    );
    eprintln!(
        "planned start {}: first sample {} allocations, later steps at most {}, whole loop {}",
        initial["plan"], law.first, law.worst_later, whole_loop
    );
    assert_eq!(
        law.first, 0,
        "heap allocations in the planned start's search"
    );
    assert_eq!(law.worst_later, 0, "heap allocations in a later step");
    assert_eq!(whole_loop, 0, "heap allocations in the loop");
}
