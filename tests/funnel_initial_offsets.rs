//! Starts inside the funnel (`docs/funnel-feedback.md` §5c, hypothesis (I)): B-mismatch from rest
//! with the tip displaced in 12 directions, and A2-mismatch with the car displaced by ±½ ε0 and
//! ±¼ ε0, under fb and ff+fb, and B-mismatch without the bias at 0.075 ε0 (1.5 mm, inside
//! the starts the prescribed level funnels cover: G = 1 and the run covered). Every run must never measure one of the law's levels on or outside
//! its funnel (`funnel_breaches` = 0), report hypothesis (I) as holding at the first sample
//! (`certificate.initial.holds`) and keep the loop; at 0.45 ε0 (9 mm) on B and at every A2
//! offset the TRUE error must also stay inside the prescribed funnel (min margin > 0). At 0.5 ε0
//! (10 mm) on B the directions along ±x leave it by 0.2 % at t ≈ 0.1 s (the non-minimum-phase
//! undershoot, §5c), so that case asserts the levels and the loop only. Before the level
//! funnels started wide, 5 of 8 directions at 10 mm lost the loop and the other 3 breached the
//! levels 170–300 times. Each run's figures are printed (`--nocapture`).

mod common;

use std::path::PathBuf;

use funnelrt::record::Summary;
use funnelrt::simulate::simulate_scenario;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::Scenario;

const B_INITIAL: &str = "initial = { kind = \"tip-offset\", tip_offset = [0.001, 0.0] }";
const A2_INITIAL: &str = "initial = { kind = \"feedforward\" }";

/// `scenarios/<file>` with the line `filed` replaced by `line`.
fn variant(file: &str, filed: &str, line: &str) -> Scenario {
    let path = common::scenario(file);
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(filed), "{file} has no `{filed}`");
    Scenario::parse(&text.replacen(filed, line, 1), &path).unwrap_or_else(|e| panic!("{e}"))
}

/// Every (tag, scenario) under fb and ff+fb, two at a time; the summaries in input order.
fn run_all(cases: Vec<(String, Scenario)>) -> Vec<(String, &'static str, Summary)> {
    let jobs: Vec<_> = cases
        .into_iter()
        .flat_map(|(tag, s)| {
            [
                ("fb", ControllerChoice::Fb),
                ("ff+fb", ControllerChoice::FfFb),
            ]
            .map(|(name, c)| (tag.clone(), name, c, s.clone()))
        })
        .collect();
    let mut out = Vec::new();
    for chunk in jobs.chunks(2) {
        let handles: Vec<_> = chunk
            .iter()
            .cloned()
            .map(|(tag, name, choice, s)| {
                std::thread::spawn(move || {
                    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR"))
                        .join(format!("initial-offsets-{tag}-{name}"));
                    let _ = std::fs::remove_dir_all(&dir);
                    let summary = match simulate_scenario(&s, choice, &dir) {
                        Ok(summary) => summary,
                        Err(funnelrt::simulate::SimError::Run { summary, .. }) => *summary,
                        Err(e) => panic!("{tag} {name}: {e}"),
                    };
                    (tag, name, summary)
                })
            })
            .collect();
        out.extend(handles.into_iter().map(|h| h.join().unwrap()));
    }
    out
}

/// Prints every run and asserts the promise on each (`funnel`: the prescribed funnel too, else
/// the levels and the loop: max ‖e‖ below ε0).
fn check(runs: &[(String, &'static str, Summary)], eps0: f64, funnel: bool) {
    let mut failures = Vec::new();
    for (tag, name, s) in runs {
        let initial = s
            .certificate
            .as_ref()
            .and_then(|c| c.get("initial"))
            .cloned()
            .unwrap_or_default();
        eprintln!(
            "{tag:>14} {name:>6}: max |e| {:.4e} m, min margin {:+.3}, level breaches {}, \
             widening {:.3}, (I) {}",
            s.max_e,
            s.min_margin,
            s.funnel_breaches,
            initial["factor"].as_f64().unwrap_or(f64::NAN),
            initial["holds"]
        );
        let held = s.completed
            && (if funnel {
                s.min_margin > 0.0
            } else {
                s.max_e < eps0
            })
            && s.funnel_breaches == 0
            && initial["holds"].as_bool() == Some(true);
        if !held {
            failures.push(format!("{tag} {name}"));
        }
    }
    assert!(failures.is_empty(), "not held: {failures:?}");
}

/// B-mismatch from rest with the tip `share` ε0 off in 12 directions (`biased`: with the filed
/// `[control.adaptive_bias]`, else without it, as the run certificate covers it).
fn b_mismatch_in_twelve_directions_with(
    share: f64,
    biased: bool,
) -> (f64, Vec<(String, &'static str, Summary)>) {
    let eps0 = variant("b-mismatch.toml", B_INITIAL, B_INITIAL).funnel.eps0;
    let cases = (0..12)
        .map(|i| {
            let (s, c) = (std::f64::consts::TAU * i as f64 / 12.0).sin_cos();
            let (dx, dy) = (share * eps0 * c, share * eps0 * s);
            let line = format!(
                "initial = {{ kind = \"tip-offset\", tip_offset = [{dx:.17e}, {dy:.17e}] }}"
            );
            let mut scenario = variant("b-mismatch.toml", B_INITIAL, &line);
            if !biased {
                scenario.control.adaptive_bias = None;
            }
            (format!("B {share} eps0 {:>3} deg", 30 * i), scenario)
        })
        .collect();
    (eps0, run_all(cases))
}

/// B-mismatch (filed, with the adaptive bias) from rest with the tip `share` ε0 off in 12
/// directions.
fn b_mismatch_in_twelve_directions(share: f64) -> (f64, Vec<(String, &'static str, Summary)>) {
    b_mismatch_in_twelve_directions_with(share, true)
}

/// Inside the range of starts that satisfy (I) on the prescribed level funnels
/// (`docs/funnel-feedback.md` §5c, "which starts the prescribed funnels cover": along c the
/// at-rest top level A(e0) ≤ ē_top bounds |cᵀδy| by βc A⁻¹(0.6) ρ_y(0) ≈ 1.8 mm on B): 1.5 mm
/// (0.075 ε0) in 12 directions, without the bias (which claim (B) refuses), keeps G = 1, and the
/// run certificate covers every run, which then holds the funnel and every level. At 0.5 ε0
/// every direction needs the widening, so no run there is covered (the limit the section
/// derives: no sizing moves it).
#[test]
fn b_mismatch_started_inside_the_unwidened_range_is_covered_in_every_direction_and_holds() {
    let (eps0, runs) = b_mismatch_in_twelve_directions_with(0.075, false);
    check(&runs, eps0, true);
    let mut not_covered = Vec::new();
    for (tag, name, s) in &runs {
        let c = s
            .certificate
            .as_ref()
            .expect("a funnel law has a certificate");
        let factor = c["initial"]["factor"].as_f64();
        if factor != Some(1.0) || c["covered"].as_bool() != Some(true) {
            not_covered.push(format!("{tag} {name}: widening {factor:?}, {}", c["run"]));
        }
    }
    assert!(not_covered.is_empty(), "{not_covered:#?}");
}

/// The planned starts (`docs/funnel-feedback.md` §5d) among `runs`: each one must hold the
/// prescribed funnel and, where `covered`, be covered by the run certificate; each run that
/// is not planned (a widened start) must not be covered. Returns how many runs were planned.
fn planned_hold_and_the_rest_is_refused(
    runs: &[(String, &'static str, Summary)],
    covered: bool,
) -> usize {
    let mut wrong = Vec::new();
    let mut planned = 0;
    for (tag, name, s) in runs {
        let c = s
            .certificate
            .as_ref()
            .expect("a funnel law has a certificate");
        let initial = &c["initial"];
        let is_covered = c["covered"].as_bool() == Some(true);
        if initial["plan"].is_object() {
            planned += 1;
            let factor = initial["factor"].as_f64();
            // The authority claim (A) of a planned start (§5d) is judged and holds.
            let authority = c["run"]["claims"]
                .as_array()
                .and_then(|claims| {
                    claims.iter().find(|claim| {
                        claim["hypothesis"]
                            .as_str()
                            .is_some_and(|h| h.starts_with("(A)"))
                    })
                })
                .and_then(|claim| claim["holds"].as_bool());
            if s.min_margin <= 0.0
                || factor >= Some(1.0)
                || (covered && !is_covered)
                || (covered && authority != Some(true))
            {
                wrong.push(format!(
                    "{tag} {name}: planned, margin {} {initial}",
                    s.min_margin
                ));
            }
        } else if is_covered {
            wrong.push(format!("{tag} {name}: widened yet covered {initial}"));
        }
    }
    assert!(wrong.is_empty(), "{wrong:#?}");
    planned
}

/// 10 mm (0.5 ε0) in 12 directions without the bias (which claim (B) refuses): every run keeps
/// every level and the loop; where the start can be planned inside the prescribed funnel
/// (§5d) the run is covered (with its authority claim (A) holding) and holds the prescribed
/// funnel, elsewhere (the widened start of §5c) it is not covered. Measured: 60°, 90°, 240°,
/// 270° planned (F′ = 0.3, the plan's drift 1.51–1.62 k, box 0.74–0.76 within e* = 0.873); the
/// other eight refused: at 0°, 150°, 180° and 330° beyond the undershoot bound of §5d at every
/// split the authority admits, at 30°, 120°, 210°, 300° no plan within the envelope, the input
/// and the authority at once (the small splits that fit the undershoot ask a drift beyond the
/// law's share of the authority: the 120°/300° starts planned at F′ = 0.1 without it breached
/// the levels).
#[test]
fn b_mismatch_started_half_a_funnel_off_is_covered_where_planned_and_keeps_every_level() {
    let (eps0, runs) = b_mismatch_in_twelve_directions_with(0.5, false);
    check(&runs, eps0, false);
    let planned = planned_hold_and_the_rest_is_refused(&runs, true);
    assert!(planned >= 8, "only {planned} of 24 runs planned");
}

#[test]
fn b_mismatch_started_nine_tenths_of_half_a_funnel_off_holds_the_funnel_and_every_level() {
    let (eps0, runs) = b_mismatch_in_twelve_directions(0.45);
    check(&runs, eps0, true);
}

#[test]
fn a2_mismatch_started_up_to_half_a_funnel_off_holds_the_funnel_and_every_level_and_is_covered_where_planned()
 {
    let eps0 = variant("a2-mismatch.toml", A2_INITIAL, A2_INITIAL)
        .funnel
        .eps0;
    let cases = [-0.5, -0.25, 0.25, 0.5]
        .into_iter()
        .map(|share| {
            let line = format!(
                "initial = {{ kind = \"car-offset\", car_offset = {:.17e} }}",
                share * eps0
            );
            (
                format!("A2 {share:+.2} eps0"),
                variant("a2-mismatch.toml", A2_INITIAL, &line),
            )
        })
        .collect();
    let runs = run_all(cases);
    check(&runs, eps0, true);
    // ±¼ ε0 is planned and covered (with claim (A)), ±½ ε0 widened and refused
    // (`docs/funnel-feedback.md` §5d, measured with the authority condition).
    let planned = planned_hold_and_the_rest_is_refused(&runs, true);
    assert!(planned >= 4, "only {planned} of 8 A2 runs planned");
}
