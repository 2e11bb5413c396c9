//! The certificate judges the run as configured (`docs/funnel-feedback.md` §5b, claims (S),
//! (B), (N), (H5)): `certificate.covered` is false below the lowest admissible rate, with the
//! adaptive bias on, with velocity noise the observer passes to the top level beyond its room,
//! and with a torque step on the unactuated tool coordinate; and
//! lowering the rate until the simulation breaks finds the certificate refusing first.

mod common;

use std::path::PathBuf;

use funnelrt::record::Summary;
use funnelrt::simulate::{SimError, simulate_scenario};
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::Scenario;

/// `scenarios/b-mismatch.toml` with `from` replaced by `to`.
fn b_mismatch_with(from: &str, to: &str) -> Scenario {
    let path = common::scenario("b-mismatch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "b-mismatch.toml has no `{from}`");
    Scenario::parse(&text.replacen(from, to, 1), &path).unwrap_or_else(|e| panic!("{e}"))
}

/// [`b_mismatch_with`] on the file without its `[control.adaptive_bias]` section (the
/// filed plant is covered only without the bias, `docs/funnel-feedback.md` §3b).
fn b_mismatch_unbiased_with(from: &str, to: &str) -> Scenario {
    let path = common::scenario("b-mismatch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let start = text
        .find("[control.adaptive_bias]")
        .expect("the file has the bias");
    let end = start + text[start..].find("\n[plant]").expect("[plant] follows");
    let text = format!("{}{}", &text[..start], &text[end..]);
    assert!(text.contains(from), "b-mismatch.toml has no `{from}`");
    let s = Scenario::parse(&text.replacen(from, to, 1), &path).unwrap_or_else(|e| panic!("{e}"));
    assert!(s.control.adaptive_bias.is_none());
    s
}

/// The summary of `choice` on `s` (also of a run that failed midway); `None` when setup refused.
fn run(tag: &str, s: &Scenario, choice: ControllerChoice) -> Option<Summary> {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("run-coverage-{tag}"));
    let _ = std::fs::remove_dir_all(&dir);
    match simulate_scenario(s, choice, &dir) {
        Ok(summary) => Some(summary),
        Err(SimError::Run { summary, .. }) => Some(*summary),
        Err(e) => {
            eprintln!("{tag}: refused at setup: {e}");
            None
        }
    }
}

/// `certificate.covered` and whether the named claim holds.
fn verdict(s: &Summary, claim: &str) -> (bool, bool) {
    let c = s.certificate.as_ref().expect("a certificate");
    let holds = c["run"]["claims"]
        .as_array()
        .expect("claims")
        .iter()
        .find(|x| x["hypothesis"].as_str().unwrap().starts_with(claim))
        .unwrap_or_else(|| panic!("no claim {claim}: {c}"))["holds"]
        .as_bool()
        .unwrap();
    (c["covered"].as_bool().unwrap(), holds)
}

#[test]
fn the_filed_b_mismatch_is_covered_and_each_unmet_run_hypothesis_is_refused() {
    let filed = run(
        "filed",
        &b_mismatch_unbiased_with("rate_hz = 1000.0", "rate_hz = 1000.0"),
        ControllerChoice::FfFb,
    )
    .unwrap();
    assert_eq!(verdict(&filed, "(S)"), (true, true));
    assert_eq!(verdict(&filed, "(B)"), (true, true));
    let slow = b_mismatch_unbiased_with("rate_hz = 1000.0", "rate_hz = 80.0");
    for (tag, choice) in [
        ("80-fb", ControllerChoice::Fb),
        ("80-ff+fb", ControllerChoice::FfFb),
    ] {
        let s = run(tag, &slow, choice).unwrap();
        assert_eq!(verdict(&s, "(S)"), (false, false), "{tag}");
    }
    // The file's bias (b_max = 0.04), funnels sized at b = 0: over the bias's range they
    // certify y only within about 3 ρ_y, (B) refuses.
    let bias = b_mismatch_with("rate_hz = 1000.0", "rate_hz = 1000.0");
    let s = run("bias", &bias, ControllerChoice::FfFb).unwrap();
    assert_eq!(verdict(&s, "(B)"), (false, false));
    // Sized for the whole range, (B) holds, but the narrower χ funnel leaves the feedforward
    // drift (H3) beyond the top level's authority (and the residual floor (H4) beyond its share
    // at b = b_max).
    let sized = b_mismatch_with(
        "\ntarget = 0.01 ",
        "\ntarget = 0.01\nsize_for_range = true ",
    );
    let s = run("bias-sized", &sized, ControllerChoice::FfFb).unwrap();
    assert_eq!(verdict(&s, "(B)"), (false, true));
    assert_eq!(verdict(&s, "(H3)"), (false, false));
    // A tool torque step (coordinate 4, unactuated): the χ top level breaches while the
    // momentum observer catches up (issue 23); the crank disturbance of the file does not enter.
    let tool = b_mismatch_unbiased_with(
        "[plant.noise]",
        "[[plant.disturbance]]\ncoordinate = 4\nvalue = 0.002\nt_start = 1.5\n\n[plant.noise]",
    );
    let s = run("tool-step", &tool, ControllerChoice::FfFb).unwrap();
    assert_eq!(verdict(&s, "(H5)"), (false, false));
    assert_eq!(verdict(&filed, "(H5)"), (true, true));
    let noisy = b_mismatch_unbiased_with("y_std = 1e-5", "y_std = 1e-5\nv_std = 3e-4");
    let s = run("noise", &noisy, ControllerChoice::FfFb).unwrap();
    assert_eq!(verdict(&s, "(N)"), (false, false));
}

#[test]
fn lowering_the_rate_until_fb_breaks_finds_the_certificate_refusing_first() {
    let mut broke = None;
    for rate in [
        1000.0, 400.0, 200.0, 150.0, 110.0, 80.0, 60.0, 50.0, 40.0, 35.0,
    ] {
        let s = b_mismatch_unbiased_with("rate_hz = 1000.0", &format!("rate_hz = {rate:.1}"));
        let Some(summary) = run(&format!("rate-{rate}"), &s, ControllerChoice::Fb) else {
            // Setup refused the rate outright: refused before any run.
            broke.get_or_insert(rate);
            continue;
        };
        let held = summary.completed && summary.funnel_breaches == 0 && summary.min_margin > 0.0;
        let (covered, _) = verdict(&summary, "(S)");
        eprintln!(
            "{rate} Hz: covered {covered}, held {held} (breaches {}, margin {:+.3})",
            summary.funnel_breaches, summary.min_margin
        );
        assert!(!covered || held, "{rate} Hz: covered but not held");
        if !held {
            broke.get_or_insert(rate);
        }
    }
    assert!(
        broke.is_some(),
        "no rate tried breaks fb: the test cannot fail"
    );
}

#[test]
fn a_tool_torque_pulse_while_the_bias_learns_is_refused_or_held() {
    // Issue 23: −2e-3 N·m on the tool (coordinate 4, unactuated) on [0.2, 0.36] s, while the
    // adaptive bias's estimate forms (the reference rests until 0.369 s): two steps.
    let pulse = "[[plant.disturbance]]\ncoordinate = 4\nvalue = -0.002\nt_start = 0.2\n\n\
                 [[plant.disturbance]]\ncoordinate = 4\nvalue = 0.002\nt_start = 0.36\n\n\
                 [plant.noise]";
    let path = common::scenario("b-mismatch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let sized_text = text.replacen(
        "\ntarget = 0.01 ",
        "\ntarget = 0.01\nsize_for_range = true ",
        1,
    );
    let with_pulse = |t: &str| {
        Scenario::parse(&t.replacen("[plant.noise]", pulse, 1), &path)
            .unwrap_or_else(|e| panic!("{e}"))
    };
    let cases = [
        ("pulse-bias", with_pulse(&text)),
        ("pulse-bias-sized", with_pulse(&sized_text)),
        (
            "pulse-unbiased",
            b_mismatch_unbiased_with("[plant.noise]", pulse),
        ),
    ];
    for (tag, s) in &cases {
        assert_eq!(s.plant.disturbances.len(), 3, "{tag}");
        for (name, choice) in [
            ("fb", ControllerChoice::Fb),
            ("ff+fb", ControllerChoice::FfFb),
        ] {
            let summary = run(&format!("{tag}-{name}"), s, choice).unwrap();
            let (covered, _) = verdict(&summary, "(B)");
            let held =
                summary.completed && summary.funnel_breaches == 0 && summary.min_margin > 0.0;
            eprintln!(
                "{tag} {name}: covered {covered}, held {held} (breaches {}, margin {:+.3})",
                summary.funnel_breaches, summary.min_margin
            );
            assert!(!covered || held, "{tag} {name}: covered but not held");
        }
    }
}
