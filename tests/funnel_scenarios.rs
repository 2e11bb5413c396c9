//! The claims of `docs/benchmark-systems.md` ("What every run reports") on the five scenarios
//! at the default 1 kHz: with fb and ff+fb
//! the TRUE output error stays inside the funnel and every recorded signal stays finite and
//! bounded, without a single saturated or breached step of the law; under mismatch the
//! feedforward alone leaves the funnel, and ff+fb has a smaller max ‖e‖, a smaller RMS ‖u_fb‖
//! and a smaller max ‖u_fb‖ after 0.2 s than fb alone.

use std::path::{Path, PathBuf};

use funnelrt::record::Summary;
use funnelrt::simulate::simulate_scenario;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::Scenario;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}.toml"));
    Scenario::load(path).unwrap_or_else(|e| panic!("{e}"))
}

/// Runs into a directory of its own per (test tag, scenario, controller).
fn run_tagged(tag: &str, name: &str, choice: ControllerChoice) -> (Summary, PathBuf) {
    let dir =
        PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("funnel-{tag}-{name}-{choice}"));
    let _ = std::fs::remove_dir_all(&dir);
    let summary = simulate_scenario(&scenario(name), choice, &dir)
        .unwrap_or_else(|e| panic!("{name} {choice}: {e}"));
    (summary, dir)
}

fn run(name: &str, choice: ControllerChoice) -> (Summary, PathBuf) {
    run_tagged("claims", name, choice)
}

/// Every number of run.csv, and the largest |u| column entry.
fn csv_is_finite_and_input_bounded(dir: &Path, bound: f64) {
    let text = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let u_cols: Vec<usize> = (0..header.len())
        .filter(|&i| header[i].starts_with('u'))
        .collect();
    for (k, line) in lines.enumerate() {
        for (i, x) in line.split(',').enumerate() {
            let x: f64 = x.parse().unwrap();
            assert!(x.is_finite(), "row {k}, column {}: {x}", header[i]);
            if u_cols.contains(&i) {
                assert!(x.abs() <= bound, "row {k}, {} = {x} > {bound}", header[i]);
            }
        }
    }
}

/// fb and ff+fb keep the true error inside the funnel over the whole horizon.
fn both_feedbacks_hold_the_funnel(name: &str, input_bound: f64) -> [Summary; 2] {
    [ControllerChoice::Fb, ControllerChoice::FfFb].map(|choice| {
        let (s, dir) = run(name, choice);
        assert!(s.completed, "{name} {choice}: {:?}", s.error);
        assert!(
            s.min_margin > 0.0,
            "{name} {choice}: the error left the funnel (min margin {})",
            s.min_margin
        );
        csv_is_finite_and_input_bounded(&dir, input_bound);
        // At 1 kHz the law never needs its defined boundary behaviour.
        assert_eq!(
            (s.gain_saturations, s.funnel_breaches),
            (0, 0),
            "{name} {choice}: saturated / breach steps"
        );
        s
    })
}

fn mismatch_claims(name: &str, input_bound: f64) {
    let (ff, _) = run(name, ControllerChoice::Ff);
    assert!(
        ff.min_margin < 0.0,
        "{name} ff stays inside (margin {})",
        ff.min_margin
    );
    let [fb, both] = both_feedbacks_hold_the_funnel(name, input_bound);
    assert!(
        both.max_e < fb.max_e,
        "{name}: max |e| ff+fb {} vs fb {}",
        both.max_e,
        fb.max_e
    );
    assert!(
        both.rms_ufb < fb.rms_ufb,
        "{name}: RMS u_fb ff+fb {} vs fb {}",
        both.rms_ufb,
        fb.rms_ufb
    );
    assert!(
        both.max_ufb_late < fb.max_ufb_late,
        "{name}: late max u_fb ff+fb {} vs fb {}",
        both.max_ufb_late,
        fb.max_ufb_late
    );
}

#[test]
fn a1_stays_in_its_funnel_with_fb_and_with_ff_plus_fb() {
    both_feedbacks_hold_the_funnel("a1", 200.0);
}

#[test]
fn a2_stays_in_its_funnel_with_fb_and_with_ff_plus_fb() {
    both_feedbacks_hold_the_funnel("a2", 100.0);
}

#[test]
fn b_nominal_stays_in_its_funnel_with_fb_and_with_ff_plus_fb() {
    both_feedbacks_hold_the_funnel("b-nominal", 10.0);
}

#[test]
fn under_mismatch_on_a2_ff_leaves_the_funnel_and_ff_plus_fb_beats_fb() {
    mismatch_claims("a2-mismatch", 100.0);
}

#[test]
fn under_mismatch_on_b_ff_leaves_the_funnel_and_ff_plus_fb_beats_fb() {
    mismatch_claims("b-mismatch", 10.0);
}

#[test]
fn two_seeded_ff_plus_fb_runs_of_b_mismatch_give_identical_recordings() {
    let (_, a) = run_tagged("det-a", "b-mismatch", ControllerChoice::FfFb);
    let first = std::fs::read(a.join("run.csv")).unwrap();
    let (_, b) = run_tagged("det-b", "b-mismatch", ControllerChoice::FfFb);
    assert!(
        first == std::fs::read(b.join("run.csv")).unwrap(),
        "run.csv differs"
    );
}
