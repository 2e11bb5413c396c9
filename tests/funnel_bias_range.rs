//! The adaptive bias certified over its range (`docs/funnel-feedback.md` §3b): on B-mismatch
//! (b_max = 0.04, ω_b = 10 1/s) with `size_for_range = true` the funnels the law is sized with
//! keep ‖δy‖ within ρ_y for every bias the filter can produce, checked without the interval
//! bounds they are derived with: at every reference row, the law's own p
//! (`ScheduleSample::apply_bias`) for b on a fine grid of [0, b_max] and b′ on a grid of
//! [−b′_max, b′_max], every extreme combination of the lemma's bounds mapped back to δy by
//! solving [c_jᵀ; pᵀ] δy exactly. The funnels of the file (sized at b = 0) are seen to leave the
//! funnel at the large biases, with the certificate's radius above that, and a b_max whose
//! range may cancel p is refused at setup.

use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::funnel::non_minimum_phase::{ChainDesign, ChainSizingError};
use funnelrt_controller::funnel::schedule::NewOutputSchedule;
use funnelrt_controller::funnel::setup::InternalModel;
use funnelrt_controller::internal::ZeroDynamics;
use funnelrt_shared::model::{Matrix, Vector};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::table::TableSample;

mod common;

fn b_mismatch(from: &str, to: &str) -> Scenario {
    let path = common::scenario("b-mismatch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "b-mismatch.toml has no `{from}`");
    Scenario::parse(&text.replacen(from, to, 1), &path).unwrap_or_else(|e| panic!("{e}"))
}

/// The nominal schedule of `scenario` (five-bar).
fn schedule_of(scenario: &Scenario) -> NewOutputSchedule<2> {
    let System::FiveBar { model, .. } = &scenario.system else {
        panic!("B is a five-bar")
    };
    let table = generate(scenario, &GeneratorOptions::default(), &mut |_| {})
        .unwrap()
        .table;
    let rows: Vec<TableSample<5, 2, 2>> = (0..table.len()).map(|i| table.sample(i)).collect();
    NewOutputSchedule::build(
        &ZeroDynamics::new(model, model.internal_coordinates()),
        &rows,
        table.sample_period(),
    )
    .unwrap()
}

/// The largest ‖δy‖ per unit ρ_y and the smallest |p| over the rows, b on 41 points of
/// [0, b_max], b′ on 9 points of [−rate, rate], and the extreme combinations of the lemma's
/// bounds (c level 0 at ±ē0, S at ±Q̄) with the funnel sizes of `design`.
fn worst_over_range(
    schedule: &NewOutputSchedule<2>,
    design: &ChainDesign,
    max: f64,
    rate: f64,
) -> (f64, f64) {
    let (mut worst, mut p_min) = (0.0f64, f64::INFINITY);
    for s in schedule.samples() {
        for i in 0..=40 {
            for j in 0..=8 {
                let b = max * i as f64 / 40.0;
                let db = rate * (j as f64 / 4.0 - 1.0);
                let mut biased = *s;
                biased.apply_bias([b, db, 0.0], &schedule.directions);
                p_min = p_min.min(biased.p.norm());
                let mut a = schedule.directions;
                a.set_row(1, &biased.p.transpose());
                let a_inv: Matrix<2, 2> = a.try_inverse().expect("[c; p^T] invertible");
                for corner in 0..4usize {
                    let sign = |bit: usize| if corner >> bit & 1 == 1 { 1.0 } else { -1.0 };
                    let rhs = Vector::<2>::new(
                        sign(1) * design.level0_bound * design.scale_other,
                        sign(0) * design.reach * design.scale_chi,
                    );
                    worst = worst.max((a_inv * rhs).norm());
                }
            }
        }
    }
    (worst, p_min)
}

#[test]
fn funnels_sized_for_the_bias_range_hold_y_for_every_bias_the_filter_can_produce() {
    let scenario = b_mismatch(
        "\ntarget = 0.01 ",
        "\ntarget = 0.01\nsize_for_range = true ",
    );
    let spec = scenario
        .control
        .adaptive_bias
        .expect("the file has the bias");
    let schedule = schedule_of(&scenario);
    let (_, design) = ChainDesign::for_scenario(&schedule, &scenario).unwrap();
    let range = design.bias_range.expect("sized for the bias's range");
    // The filter's rate bound ω_b b_max / e.
    assert!((range.rate - spec.bandwidth * spec.max / std::f64::consts::E).abs() < 1e-12);
    let (worst, p_min) = worst_over_range(&schedule, &design, spec.max, range.rate);
    // Sound: every sampled bias keeps y inside, and |p| above the interval bound.
    assert!(worst <= 1.0 + 1e-9, "|dy| reaches {worst} rho_y");
    assert!(
        p_min >= range.p_min - 1e-9,
        "|p| {p_min} < bound {}",
        range.p_min
    );
    // Tight: |p|'s bound within a few per cent of what the grid reaches; the radius within
    // 20 % (measured 0.85: R and |p| are bounded over all rows at once, as (5.1) sizes them).
    assert!(worst > 0.8, "the sizing wastes the funnel: {worst}");
    assert!(
        p_min < 1.05 * range.p_min,
        "|p| {p_min}, bound {}",
        range.p_min
    );
    let certified = design.certified_radius_biased::<2>().unwrap();
    assert!(
        worst <= certified + 1e-9 && certified <= 1.0 + 1e-9,
        "{certified}"
    );
    // The file sizes at b = 0: the same range leaves the funnel by far (the χ funnel is too wide
    // for the smallest p), and the certificate's radius says so from above.
    let filed = b_mismatch("rate_hz = 1000.0", "rate_hz = 1000.0");
    let (_, sized_at_zero) = ChainDesign::for_scenario(&schedule, &filed).unwrap();
    let (worst0, _) = worst_over_range(&schedule, &sized_at_zero, spec.max, range.rate);
    assert!(worst0 > 2.0, "sized at b = 0: {worst0} rho_y");
    let certified0 = sized_at_zero.certified_radius_biased::<2>().unwrap();
    assert!(certified0 >= worst0 - 1e-9, "{certified0} < {worst0}");
    let (at_zero, _) = worst_over_range(&schedule, &sized_at_zero, 0.0, 0.0);
    assert!(at_zero <= 1.0 + 1e-9, "sized at b = 0, at b = 0: {at_zero}");
}

#[test]
fn a_bias_range_that_may_cancel_p_is_refused_at_setup() {
    // λ_max b_max < 1 (0.07 · 12.57 = 0.88), but with the rate term ω_b b_max / e = 0.26 1/s
    // the range reaches p = 0.
    let scenario = b_mismatch("\nmax = 0.04 ", "\nmax = 0.07 ");
    let schedule = schedule_of(&scenario);
    match ChainDesign::for_scenario(&schedule, &scenario) {
        Err(ChainSizingError::BiasRange(e)) => {
            let text = e.to_string();
            assert!(text.contains("control.adaptive_bias"), "{text}");
            assert!(e.p_low <= 0.0 || e.cos >= 1.0, "{e:?}");
        }
        Err(e) => panic!("refused for another reason: {e:?}"),
        Ok(_) => panic!("b_max = 0.07 accepted"),
    }
    // A slower filter has the smaller rate bound and is accepted at the same b_max.
    let slow = b_mismatch("\nmax = 0.04 ", "\nmax = 0.07\nbandwidth = 1.0 ");
    let (_, design) = ChainDesign::for_scenario(&schedule, &slow).unwrap();
    assert!(design.bias_range.unwrap().p_min > 0.0);
}
