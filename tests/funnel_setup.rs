//! Setting the feedback up refuses what it cannot honour, with the file, field, time or value:
//! gain fields out of range, the minimum-phase law on a non-minimum-phase scenario, the
//! non-minimum-phase law on a minimum-phase one, and a control rate too low for the gains.

use std::path::{Path, PathBuf};

use funnelrt::simulate::simulate_scenario;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::Scenario;

fn text(name: &str) -> String {
    std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}.toml")),
    )
    .unwrap()
}

fn with_control(name: &str, from: &str, to: &str) -> Result<Scenario, String> {
    let t = text(name);
    assert!(t.contains(from), "{name}.toml has no `{from}`");
    Scenario::parse(&t.replacen(from, to, 1), Path::new(&format!("{name}.toml")))
        .map_err(|e| e.to_string())
}

fn setup_error(s: &Scenario) -> String {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("funnel-setup-{}", s.name));
    simulate_scenario(s, ControllerChoice::Fb, &dir)
        .unwrap_err()
        .to_string()
}

#[test]
fn gain_fields_out_of_range_are_refused_by_name() {
    for (from, to, field) in [
        (
            "time_scale = 12.0",
            "time_scale = -1.0",
            "control.time_scale",
        ),
        ("gain = 4.0", "gain = 0.0", "control.gain"),
        (
            "chi_share = 0.99",
            "level0_bound = 1.0",
            "control.level0_bound",
        ),
        ("chi_share = 0.99", "chi_share = 1.5", "control.chi_share"),
        (
            "funnel_gain_exponent = 0.5",
            "funnel_gain_exponent = 1.5",
            "control.funnel_gain_exponent",
        ),
        (
            "rate_time_constant = 0.005",
            "rate_time_constant = 0.0",
            "control.rate_time_constant",
        ),
        (
            "residual_time_constant = 0.01",
            "residual_time_constant = nan",
            "control.residual_time_constant",
        ),
        (
            "sensor_time_constant = 0.02",
            "sensor_time_constant = -0.02",
            "control.sensor_time_constant",
        ),
        (
            "rate_hz = 1000.0",
            "rate_hz = 1000.0\nalpha_max = 1.0",
            "control.alpha_max",
        ),
        (
            "rate_hz = 1000.0",
            "rate_hz = 1000.0\nnew_output_bias = -0.01",
            "control.new_output_bias",
        ),
        ("\nmax = 0.04 ", "\nmax = 0.0 ", "control.adaptive_bias.max"),
        (
            "\ntarget = 0.01 ",
            "\ntarget = 0.01\ngain = -20.0 ",
            "control.adaptive_bias.gain",
        ),
    ] {
        let err = with_control("b-mismatch", from, to).unwrap_err();
        assert!(
            err.contains(field) && err.contains("b-mismatch.toml"),
            "{field}: {err}"
        );
    }
    let err = with_control("a2", "law = \"non-minimum-phase\"", "law = \"fast\"").unwrap_err();
    assert!(err.contains("law") && err.contains("fast"), "{err}");
}

#[test]
fn the_minimum_phase_law_is_refused_on_a2_and_b_naming_the_failed_assumption() {
    // A2: κ cos α > 1 makes the gain negative (and the zero dynamics unstable).
    let s = with_control(
        "a2",
        "law = \"non-minimum-phase\"",
        "law = \"minimum-phase\"",
    )
    .unwrap();
    let err = setup_error(&s);
    assert!(
        err.contains("t = 0 s") && err.contains("not positive definite"),
        "{err}"
    );
    let s = with_control(
        "b-nominal",
        "law = \"non-minimum-phase\"",
        "law = \"minimum-phase\"",
    )
    .unwrap();
    let err = setup_error(&s);
    // B: S + Sᵀ > 0 holds, the saddle of docs/benchmark-systems.md (+11.686 1/s) is what fails.
    assert!(
        err.contains("internal dynamics are unstable") && err.contains("11.686"),
        "{err}"
    );
}

#[test]
fn the_non_minimum_phase_law_is_refused_on_a1_which_has_no_unstable_mode() {
    let s = with_control(
        "a1",
        "gain = 1.0",
        "law = \"non-minimum-phase\"\ngain = 1.0",
    )
    .unwrap();
    let err = setup_error(&s);
    assert!(err.contains("no real unstable eigenvalue"), "{err}");
}

#[test]
fn a_new_output_bias_that_cancels_p_is_refused_naming_the_field_and_lambda() {
    // docs/funnel-feedback.md §3b: p shrinks by 1 − λ b; on B λ ≈ 12 1/s, so b = 0.5 gives
    // λ b ≈ 6, for the constant bias and for the adaptive bias's largest value alike.
    for (from, to, field) in [
        (
            "rate_hz = 1000.0",
            "rate_hz = 1000.0\nnew_output_bias = 0.5",
            "control.new_output_bias",
        ),
        ("\nmax = 0.04 ", "\nmax = 0.5 ", "control.adaptive_bias.max"),
    ] {
        let err = setup_error(&with_control("b-mismatch", from, to).unwrap());
        assert!(
            err.contains(field) && err.contains("lambda") && err.contains("b-mismatch"),
            "{field}: {err}"
        );
    }
}

#[test]
fn a_control_rate_too_low_for_the_gains_is_refused_naming_the_rate() {
    let s = with_control("b-mismatch", "rate_hz = 1000.0", "rate_hz = 25.0").unwrap();
    let err = setup_error(&s);
    assert!(
        err.contains("control.rate_hz = 25") && err.contains("1.920"),
        "{err}"
    );
}

#[test]
fn a_funnel_that_shrinks_too_fast_for_the_level_lemma_is_refused_naming_the_fields() {
    let s = with_control("b-mismatch", "tau = 0.2", "tau = 0.0005").unwrap();
    let err = setup_error(&s);
    assert!(
        err.contains("a-priori level bounds")
            && err.contains("control.time_scale")
            && err.contains("[funnel] tau")
            && err.contains("b-mismatch.toml"),
        "{err}"
    );
}

#[test]
fn a_level0_bound_below_the_lemmas_is_refused_naming_condition_c0_and_the_field() {
    // C0 needs A(e0) > 1 + mu e0: every bound below 0.618 fails, whatever the funnel.
    let s = with_control("b-mismatch", "chi_share = 0.99", "level0_bound = 0.1").unwrap();
    let err = setup_error(&s);
    assert!(
        err.contains("C0")
            && err.contains("control.level0_bound = 0.1")
            && err.contains("b-mismatch.toml"),
        "{err}"
    );
    // A bound above the lemma's smallest is accepted and sizes the funnels.
    let s = with_control("b-mismatch", "chi_share = 0.99", "level0_bound = 0.8").unwrap();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("funnel-setup-level0-08");
    let summary = simulate_scenario(&s, ControllerChoice::Fb, &dir).unwrap();
    let levels = &summary.certificate.expect("certificate")["levels"];
    assert_eq!(levels["level0"].as_f64(), Some(0.8));
}

#[test]
fn the_certificate_of_b_mismatch_reports_the_level_bounds_and_the_sampled_criterion() {
    let s = Scenario::parse(&text("b-mismatch"), Path::new("b-mismatch.toml")).unwrap();
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join("funnel-setup-certificate");
    let summary = simulate_scenario(&s, ControllerChoice::FfFb, &dir).unwrap();
    let c = summary.certificate.expect("certificate");
    let levels = &c["levels"];
    // mu = (eps0 - eps_inf)/(tau eps0)/omega = 0.018/(0.2 * 0.02)/12.
    assert!((levels["mu"].as_f64().unwrap() - 0.375).abs() < 1e-12);
    // C2 bounds S = phi (chi1 - lambda chi) tighter than the box |e0| <= e0, |e1| < 1.
    let (reach, boxed) = (
        levels["reach"].as_f64().unwrap(),
        levels["box_reach"].as_f64().unwrap(),
    );
    assert!(
        reach > 0.5 * boxed && reach < 0.9 * boxed,
        "{reach} {boxed}"
    );
    // The funnels are sized with the lemma's e0, so the chains certify the prescribed funnel.
    let radius = c["sizing"]["certified_radius_factor"].as_f64().unwrap();
    assert!(radius <= 1.0 + 1e-12 && radius > 0.99, "{radius}");
    for (bound, slack) in [("level0", "level0_slack"), ("level1", "level1_slack")] {
        let (b, sl) = (
            levels[bound].as_f64().unwrap(),
            levels[slack].as_f64().unwrap(),
        );
        assert!(
            b > 0.618 && b < 0.999 && (sl - 0.05).abs() < 1e-9,
            "{bound} {b} slack {sl}"
        );
    }
    let lowest = c["sampled"]["lowest_admissible_rate_hz"].as_f64().unwrap();
    // 12 * 4 * A'(0.6) / 1.5 with A'(e) = (1 + e^2)/(1 - e^2)^2.
    assert!(
        (lowest - 48.0 * (1.36 / 0.64f64.powi(2)) / 1.5).abs() < 1e-9,
        "{lowest}"
    );
    let text = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(
        text.contains("\"certificate\"")
            && text.contains("level1_slack")
            && text.contains("certified_radius_factor")
    );
}
