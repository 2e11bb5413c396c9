//! The tracking error every command carries (`signals::Tracking`) is computed once, by the law,
//! and is the error the run is judged by up to what the law cannot see: on B-mismatch, for every
//! controller, each step's command carries a tracking error whose funnel radius is the
//! scenario's at that time (bit for bit) and whose error differs from the TRUE one (true output
//! against the reference) by no more than the sensor noise and the sensor filter let it.

use std::path::PathBuf;

use clap::ValueEnum as _;
use funnelrt::record::{Sample, SampleSink};
use funnelrt::simulate::run_loop;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::Scenario;

mod common;

/// Per sample: the law's tracking against the recording's truth.
#[derive(Default)]
struct Compare {
    samples: usize,
    untracked: usize,
    radius_differs: usize,
    max_gap: f64,
    max_true: f64,
}

impl SampleSink<5, 2> for Compare {
    fn push_sample(&mut self, s: &Sample<'_, 5, 2>) {
        self.samples += 1;
        let Some(tracking) = s.command.tracking else {
            self.untracked += 1;
            return;
        };
        self.radius_differs += usize::from(tracking.funnel.to_bits() != s.funnel.to_bits());
        let truth = s.y - s.y_ref;
        self.max_gap = self.max_gap.max((tracking.e - truth).norm());
        self.max_true = self.max_true.max(truth.norm());
    }
}

fn compare(choice: ControllerChoice) -> Compare {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml");
    let s = Scenario::load(path).unwrap();
    let best = common::BestFiveBarLaw::of(&s);
    let setup = common::BestFiveBarLaw { choice, ..best };
    let mut law = setup.build(&s);
    // B-mismatch starts at rest with a tip offset, not on the table's initial state.
    let (mut plant, timing) = common::fivebar_plant_at_start(&s);
    let mut sink = Compare::default();
    run_loop(
        &mut plant,
        law.as_mut(),
        &setup.reference,
        &s.funnel,
        &timing,
        &mut sink,
    )
    .expect("B-mismatch runs to its end");
    sink
}

#[test]
fn every_command_carries_the_error_its_law_measured() {
    // The tip sensor's noise is σ = 1e-5 m per coordinate (scenarios/b-mismatch.toml): 5σ·√2
    // bounds the gap of a raw measurement over 3001 samples; the funnel laws' filtered sensor
    // stays within it too.
    let bound = 5.0 * 1e-5 * 2f64.sqrt();
    for &choice in ControllerChoice::value_variants() {
        let c = compare(choice);
        assert_eq!(c.samples, 3001, "{choice}");
        assert_eq!(c.untracked, 0, "{choice}: steps without a tracking error");
        assert_eq!(
            c.radius_differs, 0,
            "{choice}: radius not the funnel's at t_k"
        );
        assert!(
            c.max_gap <= bound,
            "{choice}: the law's error is {:.3e} m from the true one (bound {bound:.3e})",
            c.max_gap
        );
        // The check can fail: the true error is not itself within the bound for `none`.
        if choice == ControllerChoice::None {
            assert!(c.max_true > 100.0 * bound, "{choice}: {:.3e}", c.max_true);
        }
    }
}
