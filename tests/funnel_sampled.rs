//! The sampled-data criterion of the non-minimum-phase law (`docs/funnel-feedback.md` §6) is
//! conservative on B-mismatch: at every rate the setup certificate calls covered, fb and ff+fb
//! keep the true error in the funnel and no level of the law is ever measured on or outside its
//! funnel; the row of an uncovered rate may fail, and the sweep records where (time, level).
//! Down to 80 Hz (below the lowest admissible rate) every level holds for both controllers.

use std::path::PathBuf;

use funnelrt::results::rate_sweep;

#[test]
fn every_rate_the_certificate_covers_holds_every_level_on_b_mismatch() {
    let file = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml");
    let work = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("funnel-sampled-sweep");
    let outcomes = rate_sweep(
        &file,
        &[1000.0, 500.0, 200.0, 110.0, 100.0, 80.0, 60.0],
        &work,
    )
    .unwrap();
    let mut covered = 0;
    let mut uncovered = 0;
    for o in &outcomes {
        let s = o
            .result
            .as_ref()
            .unwrap_or_else(|e| panic!("{}: {e}", o.rate_hz));
        let cert = s
            .certificate
            .as_ref()
            .expect("the law reports its certificate");
        let slack = cert["sampled"]["rate_slack_hz"].as_f64().unwrap();
        if slack >= 0.0 {
            covered += 1;
            assert!(
                o.holds_funnel(),
                "{} at {} Hz is covered (slack {slack} Hz) but fails: margin {}, first breach {:?}",
                o.controller,
                o.rate_hz,
                s.min_margin,
                s.first_breach
            );
        } else {
            uncovered += 1;
        }
        // Issue #11's goal: no level of either controller breached from 1000 Hz down to 80 Hz,
        // below the computed lowest admissible rates (106 Hz for ff+fb, 180 Hz for fb, whose top
        // levels also carry the feedforward's demand).
        if o.rate_hz >= 80.0 {
            assert!(
                o.holds_funnel(),
                "{} at {} Hz: margin {}, first breach {:?}",
                o.controller,
                o.rate_hz,
                s.min_margin,
                s.first_breach
            );
        }
    }
    // The sweep reaches below the criterion, so the test can see an optimistic criterion.
    assert!(
        covered >= 6 && uncovered >= 4,
        "{covered} covered, {uncovered} not"
    );
}
