//! The plant-coverage estimate of the non-minimum-phase law (`docs/funnel-feedback.md` §5b)
//! against independent references: on the nominal plant the zero of the new output is the
//! frozen stable eigenvalue of the internal dynamics (B: the schedule's own range; A2: the
//! closed form −1.300 of `docs/benchmark-systems.md`) and the true-to-nominal gain ratio is 1,
//! which checks the schedule's Γ̃⁻¹ through an independent linearization; and the verdict is
//! conservative against closed-loop simulation on B variants: every variant it covers holds
//! the funnel with ff+fb, and the variants that lose it (tool damper removed, spring −50 %)
//! are not covered.

use std::path::{Path, PathBuf};

use funnelrt::coverage::scenario_coverage;
use funnelrt::simulate::simulate_scenario;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::funnel::coverage::NominalLaw;
use funnelrt_controller::funnel::schedule::NewOutputDesign;
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::sweep::RangeSet;

fn scenario(name: &str) -> Scenario {
    Scenario::load(
        PathBuf::from(env!("CARGO_MANIFEST_DIR"))
            .join("scenarios")
            .join(name),
    )
    .unwrap()
}

/// `scenarios/b-mismatch.toml` without its `[control.adaptive_bias]` section: these tests judge
/// the plant estimate of the law sized at b = 0 (the bias's range has its own tests,
/// `tests/funnel_bias_range.rs`, `tests/funnel_run_coverage.rs`).
fn b_mismatch_text_without_bias() -> String {
    let text = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml"),
    )
    .unwrap();
    let start = text
        .find("[control.adaptive_bias]")
        .expect("the file has the bias");
    let end = start + text[start..].find("\n[plant]").expect("[plant] follows");
    format!("{}{}", &text[..start], &text[end..])
}

/// `scenarios/b-mismatch.toml` (without the bias) with the plant's parameters replaced by
/// `params` (TOML inline table body), written into the test's temporary directory and loaded.
fn b_variant(label: &str, params: &str) -> Scenario {
    let base = b_mismatch_text_without_bias();
    let line = base
        .lines()
        .find(|l| l.starts_with("params = {"))
        .expect("b-mismatch has a plant params line");
    let text = base.replace(line, &format!("params = {{ {params} }}"));
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("coverage-{label}.toml"));
    std::fs::write(&path, text).unwrap();
    Scenario::load(&path).unwrap()
}

#[test]
fn on_the_nominal_five_bar_the_zero_is_the_stable_mode_and_the_gain_ratio_is_one() {
    let s = scenario("b-nominal.toml");
    let table = generate(&s, &GeneratorOptions::default(), &mut |_| {})
        .unwrap()
        .table;
    let System::FiveBar { model, .. } = &s.system else {
        panic!("five-bar")
    };
    let law = NominalLaw::new::<2>(&s, model, &table).unwrap();
    let c = law.coverage::<2>(model, 25);
    assert!(c.covered, "{c:?}");
    assert!(c.rows > 100, "{c:?}");
    // Independent of the schedule's frozen eigenvalues: the zero comes from the transfer
    // function of a finite-difference linearization in another chart.
    let [lo, hi] = law.frozen_stable();
    assert!(
        c.worst_zero >= lo - 1e-3 && c.worst_zero <= hi + 1e-3,
        "zero {} outside the frozen stable range [{lo}, {hi}]",
        c.worst_zero
    );
    assert!((c.gain_ratio - 1.0).abs() < 2e-3, "{c:?}");
    assert!(c.top_drift < 1e-6 && c.residual_floor < 1e-3, "{c:?}");
}

#[test]
fn on_the_nominal_car_the_zero_is_the_closed_form_stable_eigenvalue() {
    let s = scenario("a2.toml");
    let table = generate(&s, &GeneratorOptions::default(), &mut |_| {})
        .unwrap()
        .table;
    let System::Car { model, .. } = &s.system else {
        panic!("car")
    };
    let c = NominalLaw::new::<0>(&s, model, &table)
        .unwrap()
        .coverage::<0>(model, 25);
    assert!(c.covered, "{c:?}");
    assert!((c.worst_zero + 1.300).abs() < 2e-3, "{c:?}");
    assert!((c.gain_ratio - 1.0).abs() < 1e-4, "{c:?}");
}

#[test]
fn the_verdict_is_conservative_against_the_closed_loop_on_b_variants() {
    // (label, the true plant's parameters)
    let cases = [
        (
            "b-mismatch",
            "mt = 0.48, k = 0.085, d = 0.0075, l2 = 0.2525",
        ),
        ("tool-damper-removed", "d = 0.0"),
        ("spring-half", "k = 0.05"),
        ("spring-plus-33", "k = 0.133"),
        ("tool-mass-plus-20", "mt = 0.48"),
        ("tool-mass-minus-23", "mt = 0.308"),
        ("damper-minus-19", "d = 0.00405"),
        ("distal-mass-half", "md = 0.3"),
    ];
    // Every variant keeps the nominal model, hence the same feedforward table.
    let table = generate(
        &scenario("b-mismatch.toml"),
        &GeneratorOptions::default(),
        &mut |_| {},
    )
    .unwrap()
    .table;
    let mut not_covered = Vec::new();
    for (label, params) in cases {
        let s = b_variant(label, params);
        let out = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!("coverage-run-{label}"));
        let summary = match simulate_scenario(&s, ControllerChoice::FfFb, &out) {
            Ok(summary) => summary,
            Err(funnelrt::simulate::SimError::Run { summary, .. }) => *summary,
            Err(e) => panic!("{label}: {e}"),
        };
        let c = scenario_coverage(&s, &table)
            .unwrap()
            .expect("non-minimum-phase");
        let held = summary.completed && summary.min_margin > 0.0;
        // The summary carries the same verdict (certificate.plant).
        let recorded = &summary.certificate.as_ref().expect("certificate")["plant"]["covered"];
        assert_eq!(recorded.as_bool(), Some(c.covered), "{label}");
        assert!(
            !c.covered || held,
            "{label}: covered but ff+fb lost the funnel (min margin {}): {c:?}",
            summary.min_margin
        );
        if !c.covered {
            not_covered.push(label);
        }
        if !held {
            assert!(!c.covered, "{label}");
        }
    }
    // The two variants that lose the loop or the funnel are among the refused ones.
    for label in ["tool-damper-removed", "spring-half"] {
        assert!(not_covered.contains(&label), "{label}: {not_covered:?}");
    }
    // and the estimate is not vacuous: the scenario itself and most variants are covered.
    assert!(not_covered.len() <= 3, "{not_covered:?}");
}

/// The plants at the corners of the scenario's `[sweep]` range set `set` in the swept
/// parameters other than `skip` (each at nominal·(1 ± r)), around the NOMINAL five-bar.
fn sweep_corners(s: &Scenario, set: RangeSet, skip: &str) -> Vec<(String, FiveBar)> {
    let System::FiveBar { model, .. } = &s.system else {
        panic!("five-bar")
    };
    let sweep = s.sweep.as_ref().expect("[sweep]");
    let ranges: Vec<_> = sweep
        .ranges(set)
        .expect("range set")
        .params
        .iter()
        .filter(|r| r.key != skip)
        .collect();
    (0..1usize << ranges.len())
        .map(|mask| {
            let mut p = model.params;
            let mut label = String::new();
            for (bit, r) in ranges.iter().enumerate() {
                let sign = if mask >> bit & 1 == 1 { 1.0 } else { -1.0 };
                let field = match r.key.as_str() {
                    "mt" => &mut p.mt,
                    "k" => &mut p.k,
                    "d" => &mut p.d,
                    "l2" => &mut p.l2,
                    other => panic!("unexpected swept key {other}"),
                };
                *field = r.nominal * (1.0 + sign * r.relative);
                label += &format!("{} {:+.0} % ", r.key, sign * r.relative * 100.0);
            }
            (label, FiveBar::new(p, model.delta0).expect("valid corner"))
        })
        .collect()
}

#[test]
fn the_biased_new_output_keeps_the_zeros_of_the_moderate_box_in_the_left_half_plane() {
    // docs/funnel-feedback.md §3b: unbiased, the corners with the damper at -50 % put a zero of
    // the new output into the right half plane inside the loop's band (the mechanism that
    // loses d = 0); with the bias b = 0.02 every corner of the moderate box in mt, k, d has its zeros in
    // the band in the left half plane (the slowest, the stable mode slowed by the mismatch,
    // at -4.3 1/s on one corner), and on the nominal plant the zero is still the frozen stable
    // mode. p shrinks by the factor 1 - lambda b of §3b. The l2 corners are left out: a length
    // error changes the output map and gives a fast zero near the band's edge (+123 1/s at
    // l2 +1 %) that the bias does not move (§3b).
    let s = b_variant("unbiased", "mt = 0.48, k = 0.085, d = 0.0075, l2 = 0.2525");
    assert!(s.control.adaptive_bias.is_none());
    let table = generate(&s, &GeneratorOptions::default(), &mut |_| {})
        .unwrap()
        .table;
    let System::FiveBar { model, .. } = &s.system else {
        panic!("five-bar")
    };
    let stride = 200;
    let corners = sweep_corners(&s, RangeSet::Moderate, "l2");
    assert_eq!(corners.len(), 8);
    let unbiased =
        NominalLaw::with_design::<2>(&s, model, &table, &NewOutputDesign::default()).unwrap();
    let rhp: Vec<&str> = corners
        .iter()
        .filter(|(_, plant)| unbiased.coverage::<2>(plant, stride).worst_zero > 0.0)
        .map(|(label, _)| label.as_str())
        .collect();
    assert!(
        rhp.iter().any(|l| l.contains("d -50 %")),
        "the unbiased design should have a right-half-plane zero at a low-damper corner: {rhp:?}"
    );
    let bias = 0.02;
    let biased =
        NominalLaw::with_design::<2>(&s, model, &table, &NewOutputDesign { bias }).unwrap();
    for (label, plant) in &corners {
        let c = biased.coverage::<2>(plant, stride);
        assert!(
            c.worst_zero < -1.0,
            "{label}: zero {:+.2} 1/s with the bias {bias}",
            c.worst_zero
        );
    }
    let nominal = biased.coverage::<2>(model, stride);
    let [lo, hi] = biased.frozen_stable();
    assert!(
        nominal.worst_zero >= lo - 1e-2 && nominal.worst_zero <= hi + 1e-2,
        "nominal zero {} outside the frozen stable range [{lo}, {hi}]",
        nominal.worst_zero
    );
    let (s0, s1) = (unbiased.schedule(), biased.schedule());
    let ratio = s1.p_min / s0.p_min;
    let [lambda_lo, _] = s0.frozen_unstable;
    assert!(
        ratio >= 1.0 - s0.lambda_max * bias - 0.02 && ratio <= 1.0 - lambda_lo * bias + 0.02,
        "min |p| ratio {ratio} against 1 - lambda b for lambda in [{lambda_lo}, {}]",
        s0.lambda_max
    );
}
