//! The non-minimum-phase law's top-level gain follows the funnel, k(t) = k (ε∞/ρ(t))^β
//! (`[control] funnel_gain_exponent`, `docs/funnel-feedback.md` §4 item 5): on B-mismatch
//! (β = 0.5) against the same file with β = 0, the first command is the constant-gain one times
//! (ε∞/ε0)^β exactly (the levels do not depend on k, so only the gain differs at t = 0), and
//! correcting the initial 1 mm offset with the smaller early gain costs less feedback effort
//! (RMS and max ‖u_fb‖) without costing funnel margin.

mod common;

use std::path::{Path, PathBuf};

use funnelrt::record::Summary;
use funnelrt::simulate::simulate_scenario;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::Scenario;

const FILED: &str = "funnel_gain_exponent = 0.5";

/// `scenarios/b-mismatch.toml` with its funnel-gain line replaced by `line`.
fn b_mismatch_with(line: &str) -> Scenario {
    let path = common::scenario("b-mismatch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(FILED), "b-mismatch.toml has no `{FILED}`");
    Scenario::parse(&text.replacen(FILED, line, 1), &path).unwrap_or_else(|e| panic!("{e}"))
}

/// ff+fb on `s` into a directory of its own; the summary and the first row's u_fb.
fn run(tag: &str, s: &Scenario) -> (Summary, [f64; 2]) {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("gain-schedule-{tag}"));
    let _ = std::fs::remove_dir_all(&dir);
    let summary = simulate_scenario(s, ControllerChoice::FfFb, &dir).unwrap();
    assert!(summary.completed, "{tag}: {:?}", summary.error);
    (summary, first_feedback(&dir))
}

/// u_fb of the first recorded row of `dir/run.csv`.
fn first_feedback(dir: &Path) -> [f64; 2] {
    let (header, rows) = common::csv(&dir.join("run.csv"));
    let first = |name: &str| common::column(&header, &rows, name)[0].parse().unwrap();
    [first("ufb1"), first("ufb2")]
}

#[test]
fn the_gain_starts_at_its_funnel_share_and_corrects_the_offset_with_less_effort() {
    let filed = b_mismatch_with(FILED);
    let constant = b_mismatch_with("funnel_gain_exponent = 0.0");
    let share = (filed.funnel.eps_inf / filed.funnel.eps0).powf(0.5);
    let (gentle, u_gentle) = run("filed", &filed);
    let (full, u_full) = run("constant", &constant);
    for j in 0..2 {
        assert!(u_full[j].abs() > 1e-2, "{u_full:?}");
        assert!(
            (u_gentle[j] - share * u_full[j]).abs() <= 1e-12 * u_full[j].abs(),
            "u_fb(0) {u_gentle:?} against {share} x {u_full:?}"
        );
    }
    // The certificate reports the least share.
    let least = &gentle.certificate.as_ref().unwrap()["sampled"]["least_gain_share"];
    assert!((least.as_f64().unwrap() - share).abs() < 1e-12, "{least}");
    assert!(
        gentle.rms_ufb < 0.95 * full.rms_ufb && gentle.max_ufb < 0.5 * full.max_ufb,
        "RMS / max u_fb {} / {} against {} / {}",
        gentle.rms_ufb,
        gentle.max_ufb,
        full.rms_ufb,
        full.max_ufb
    );
    assert!(
        gentle.min_margin > full.min_margin - 0.01 && gentle.max_e <= full.max_e,
        "margin / max e {} / {} against {} / {}",
        gentle.min_margin,
        gentle.max_e,
        full.min_margin,
        full.max_e
    );
}
