//! The coverage verdict (`docs/funnel-feedback.md` §5b) refuses a plant when any one of its
//! hypotheses fails, and says which: each of H1–H4 is made to fail alone on rows that
//! otherwise pass, and the worst row decides (the row that fails is not the first one, so a
//! verdict that kept the best row instead of the worst would pass it).

use funnelrt_controller::funnel::coverage::{
    DRIFT_SHARE, FLOOR_SHARE, GAIN_RATIO_MARGIN, PlantCoverage, RowCheck,
};
use funnelrt_controller::funnel::gain::{FunnelGain, TopLevelGain, chain_gain};
use funnelrt_controller::funnel::non_minimum_phase::{ChainDesign, TOP_LEVEL_RANGE};
use funnelrt_controller::funnel::top_level::Coupling;
use funnelrt_shared::funnel::ExponentialFunnel;
use nalgebra::Complex;

fn design() -> ChainDesign {
    ChainDesign {
        omega: 12.0,
        gain: 4.0,
        funnel_gain_exponent: 0.0,
        alpha: FunnelGain::new(10.0),
        top: TopLevelGain::new(0.5),
        level0_bound: 0.5,
        level1_bound: 1.0,
        reach: 1.0,
        recovery: 1.0,
        scale_other: 0.1,
        scale_chi: 0.99,
        rate_time_constant: 0.005,
        residual_time_constant: 0.01,
        smoothing_time_constant: 0.0,
        residual_acceleration: false,
        sensor_time_constant: 0.02,
        adaptive_bias: None,
        bias_range: None,
    }
}

fn funnel() -> ExponentialFunnel {
    ExponentialFunnel {
        eps0: 0.02,
        eps_inf: 0.002,
        tau: 0.2,
    }
}

/// The drift limit of [`design`]: DRIFT_SHARE k A(ē_top).
fn drift_limit() -> f64 {
    DRIFT_SHARE * design().gain * chain_gain(TOP_LEVEL_RANGE)
}

/// A row at time `t` that passes every hypothesis with room: one stable zero at −5 1/s, the
/// nominal gain ratio, a tenth of the drift limit and of the floor share.
fn good_row(t: f64) -> RowCheck {
    RowCheck {
        t,
        zeros: vec![Complex::new(-5.0, 0.0)],
        gain_ratio: 1.0,
        coupling: Coupling::nominal(),
        top_drift: 0.1 * drift_limit(),
        feedback_drift: 0.1 * drift_limit(),
        residual_floor: 0.1 * FLOOR_SHARE,
    }
}

fn verdict(rows: &[RowCheck]) -> PlantCoverage {
    PlantCoverage::from_rows(rows, &design(), &funnel())
}

/// Three good rows with the middle one changed by `spoil`: the verdict fails with exactly one
/// reason, the one that starts with `tag`.
fn fails_alone(tag: &str, spoil: impl Fn(&mut RowCheck)) -> PlantCoverage {
    let mut rows = vec![good_row(0.0), good_row(0.5), good_row(1.0)];
    spoil(&mut rows[1]);
    let v = verdict(&rows);
    assert!(!v.covered, "{tag}: covered: {v:?}");
    assert_eq!(v.failed.len(), 1, "{tag} alone: {:?}", v.failed);
    assert!(v.failed[0].starts_with(tag), "{tag}: {:?}", v.failed);
    v
}

#[test]
fn rows_that_pass_every_hypothesis_are_covered() {
    let v = verdict(&[good_row(0.0), good_row(0.5), good_row(1.0)]);
    assert!(v.covered && v.failed.is_empty(), "{v:?}");
    assert_eq!(v.rows, 3);
    assert_eq!(v.worst_zero, -5.0);
    assert_eq!(v.gain_ratio, 1.0);
    assert_eq!(v.top_drift, 0.1 * drift_limit());
    assert_eq!(v.drift_limit, drift_limit());
}

#[test]
fn an_unstable_zero_inside_the_band_fails_h1_alone() {
    let v = fails_alone("(H1)", |r| r.zeros.push(Complex::new(0.5, 1.0)));
    assert_eq!(v.worst_zero, 0.5);
}

#[test]
fn a_zero_slower_than_the_funnel_shrinks_fails_h1_alone() {
    // Stable, but decaying slower than sup ϕ′/ϕ: not enough.
    let margin = verdict(&[good_row(0.0)]).stable_margin;
    assert!(margin > 0.0);
    fails_alone("(H1)", |r| r.zeros = vec![Complex::new(-0.5 * margin, 0.0)]);
}

#[test]
fn an_unstable_zero_beyond_the_band_does_not_count() {
    // A parasitic zero faster than the loop is outside the hypothesis.
    let band = verdict(&[good_row(0.0)]).band;
    let mut rows = vec![good_row(0.0), good_row(0.5)];
    rows[1].zeros.push(Complex::new(2.0 * band, 0.0));
    let v = verdict(&rows);
    assert!(v.covered, "{v:?}");
    assert_eq!(v.worst_zero, -5.0);
}

#[test]
fn a_gain_ratio_below_its_margin_fails_h2_alone() {
    let v = fails_alone("(H2)", |r| r.gain_ratio = 0.5 * GAIN_RATIO_MARGIN);
    assert_eq!(v.gain_ratio, 0.5 * GAIN_RATIO_MARGIN);
}

#[test]
fn a_wrong_sign_of_the_gain_fails_h2_alone() {
    fails_alone("(H2)", |r| r.gain_ratio = -1.0);
}

#[test]
fn a_coupling_that_is_not_row_dominant_fails_h2_prime_alone_while_h2_passes() {
    // The issue-23 counterexample: symmetric part I (so (H2)'s ratio is 1), row dominance −2.
    let m = nalgebra::Matrix2::new(1.0, 3.0, -3.0, 1.0);
    let v = fails_alone("(H2')", |r| r.coupling = Coupling::of(&m));
    assert_eq!(v.gain_ratio, 1.0);
    assert_eq!(v.coupling.dominance, -2.0);
}

#[test]
fn a_drift_beyond_the_top_levels_authority_fails_h3_alone() {
    let v = fails_alone("(H3)", |r| r.top_drift = 1.5 * drift_limit());
    assert_eq!(v.top_drift, 1.5 * drift_limit());
}

#[test]
fn a_residual_floor_beyond_its_share_fails_h4_alone() {
    let v = fails_alone("(H4)", |r| r.residual_floor = 1.2 * FLOOR_SHARE);
    assert_eq!(v.residual_floor, 1.2 * FLOOR_SHARE);
}

#[test]
fn no_rows_are_not_covered() {
    let v = verdict(&[]);
    assert!(!v.covered);
    assert!(
        v.failed
            .iter()
            .any(|f| f.contains("could not be linearized")),
        "{:?}",
        v.failed
    );
}

/// A planned start's drift (`docs/funnel-feedback.md` §5d, claim (A)): each row's drift at the
/// full gain rescaled by ρ_y/ρ̃ at its time, plus the plan's own drift on the rows up to the
/// plan's end and on the first row after it (so that a sparse row grid still meets it), the
/// worst row deciding; the drift of the feedforward error with the feedforward, the whole
/// demand's for fb.
#[test]
fn a_planned_starts_drift_rescales_each_row_and_adds_the_plan_where_it_lasts() {
    let mut rows = vec![good_row(0.0), good_row(0.5), good_row(1.0)];
    rows[2].top_drift = 0.3 * drift_limit();
    rows[1].feedback_drift = 0.4 * drift_limit();
    let v = verdict(&rows);
    let k = design().gain;
    let (low, mid, high) = (
        0.1 * drift_limit() / k,
        0.3 * drift_limit() / k,
        0.4 * drift_limit() / k,
    );
    let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b.abs();
    // No rescaling, no plan: the largest row.
    assert!(close(v.planned_start_drift(true, |_| 1.0, 0.0, 0.0), mid));
    assert!(close(v.planned_start_drift(false, |_| 1.0, 0.0, 0.0), high));
    // The plan ends at 0.2 s: it goes with the rows at 0 and 0.5 s, not with the one at 1 s.
    assert!(close(
        v.planned_start_drift(true, |_| 1.0, 5.0, 0.2),
        low + 5.0
    ));
    assert!(close(v.planned_start_drift(true, |_| 1.0, 0.01, 0.2), mid));
    // ρ_y/ρ̃ = 3 at the last row only.
    let ratio = |t: f64| if t > 0.9 { 3.0 } else { 1.0 };
    assert!(close(
        v.planned_start_drift(true, ratio, 0.0, 0.2),
        3.0 * mid
    ));
    assert!(
        verdict(&[])
            .planned_start_drift(true, |_| 1.0, 0.0, 0.2)
            .is_nan()
    );
}
