//! `funnelrt run` (controller and plant as two processes) of B-mismatch with every controller
//! behind the scenario's plant (the ff+lqr baseline included), and with ff+fb behind every plant
//! `--plant` offers (our plant and its variants, MuJoCo, a replayed recording; the Python A1
//! plant on A1): each completes, and the funnel controllers keep the error inside the funnel.

mod common;

use std::path::{Path, PathBuf};

use funnelrt_controller::choice::ControllerChoice;

/// Horizon of the runs (s): the reference moves over [1, 2] s, the disturbance starts at 1.5 s.
const HORIZON: f64 = 2.2;

/// Stale cycles up to which the funnel is still asserted: periods on the safe input (a plant
/// stalled past the stale limit by machine load) are outside the guarantee; a few isolated ones
/// (a quiet machine has one or two per run) leave the margin near 0.34.
const STALE_TOLERATED: u64 = 10;

/// One run through the launcher: its directory, summary and controller report.
struct Run {
    dir: PathBuf,
    summary: serde_json::Value,
    controller: serde_json::Value,
}

fn run(scenario: &Path, name: &str, extra: &[&str]) -> Run {
    let dir = common::out_dir(&format!("run_matrix-{name}"));
    assert!(
        common::run_launcher(scenario, &dir, &format!("run_{name}"), extra),
        "funnelrt run {extra:?} failed (see {})",
        dir.display()
    );
    Run {
        summary: common::json(&dir.join("summary.json")),
        controller: common::json(&dir.join("controller.json")),
        dir,
    }
}

/// The run completed; with `funnel`, its min margin is > 0 unless load left too many stale cycles.
fn check(run: &Run, what: &str, funnel: bool) {
    assert_eq!(run.summary["completed"], true, "{what}: {}", run.summary);
    let margin = run.summary["min_margin"].as_f64().unwrap();
    let stale = run.controller["stale_cycles"].as_u64().unwrap();
    println!(
        "{what}: max_e {} min_margin {margin} stale cycles {stale}",
        run.summary["max_e"]
    );
    if funnel
        && common::load_guard(
            &format!("run_controllers: funnel of {what}"),
            "stale cycles",
            stale,
            STALE_TOLERATED,
        )
    {
        assert!(margin > 0.0, "{what} left the funnel: min margin {margin}");
    }
}

#[test]
fn run_completes_b_mismatch_with_every_controller_and_the_feedback_ones_stay_in_the_funnel() {
    let dir = common::out_dir("run_controllers");
    let scenario = common::with_horizon("b-mismatch.toml", HORIZON, &dir);
    for choice in [
        ControllerChoice::None,
        ControllerChoice::Ff,
        ControllerChoice::Fb,
        ControllerChoice::FfFb,
        ControllerChoice::FfLqr,
    ] {
        let r = run(
            &scenario,
            &choice.name().replace('+', ""),
            &["--controller", choice.name()],
        );
        assert_eq!(r.summary["controller"], choice.name());
        // The funnel laws' setup certificate reaches the real-time run's summary, with the
        // plant coverage of B-mismatch (not covered with the adaptive bias on: (H4) at b_max,
        // docs/funnel-feedback.md §3b, §5b).
        let certificate = &r.summary["certificate"];
        if matches!(choice, ControllerChoice::Fb | ControllerChoice::FfFb) {
            assert!(
                certificate["sampled"]["lowest_admissible_rate_hz"].is_f64(),
                "{certificate}"
            );
            assert!(certificate["levels"]["level1"].is_f64(), "{certificate}");
            assert_eq!(certificate["plant"]["covered"], false, "{certificate}");
            assert!(
                certificate["sizing"]["certified_radius_factor_biased"].as_f64() > Some(1.0),
                "{certificate}"
            );
        } else {
            assert!(certificate.is_null(), "{choice}: {certificate}");
        }
        check(
            &r,
            &format!("b-mismatch {choice}"),
            matches!(choice, ControllerChoice::Fb | ControllerChoice::FfFb),
        );
    }
}

#[test]
fn run_completes_b_mismatch_ff_fb_behind_every_plant_and_stays_in_the_funnel() {
    let dir = common::out_dir("run_plants");
    let scenario = common::with_horizon("b-mismatch.toml", HORIZON, &dir);
    for plant in ["scenario", "nominal", "perturbed", "disturbed", "noisy"] {
        let r = run(
            &scenario,
            plant,
            &["--controller", "ff+fb", "--plant", plant],
        );
        check(&r, &format!("b-mismatch ff+fb --plant {plant}"), true);
        if plant == "perturbed" {
            // A noise-free recording: replayed, the controller sees what it saw.
            let replay = format!("replay:{}", r.dir.join("plant.csv").display());
            let rr = run(
                &scenario,
                "replay",
                &["--controller", "ff+fb", "--plant", &replay],
            );
            check(&rr, "b-mismatch ff+fb --plant replay", true);
        }
    }
    if common::require(
        "run_controllers: b-mismatch ff+fb --plant mujoco",
        common::python_imports("iceoryx2, mujoco"),
    ) {
        let r = run(
            &scenario,
            "mujoco",
            &["--controller", "ff+fb", "--plant", "mujoco"],
        );
        check(&r, "b-mismatch ff+fb --plant mujoco", true);
        let plant = common::json(&r.dir.join("plant.json"));
        println!(
            "MuJoCo step time per period {} us, loop gap max {} m",
            plant["step_time_us"], plant["loop_gap_max_m"]
        );
        assert!(plant["loop_gap_max_m"].as_f64().unwrap() < 1e-6);
        // B-nominal starts on the table's initial state (moving, some velocities negative): the
        // launcher hands MuJoCo the state from the table it solved once.
        let nominal = common::with_horizon("b-nominal.toml", HORIZON, &dir);
        let r = run(
            &nominal,
            "mujoco-nominal",
            &["--controller", "ff+fb", "--plant", "mujoco"],
        );
        check(&r, "b-nominal ff+fb --plant mujoco", true);
    }
    if common::require(
        "run_controllers: a1 ff+fb --plant python",
        common::python_imports("iceoryx2"),
    ) {
        let a1 = common::with_horizon("a1.toml", HORIZON, &dir);
        let r = run(
            &a1,
            "python",
            &["--controller", "ff+fb", "--plant", "python"],
        );
        check(&r, "a1 ff+fb --plant python", true);
    }
}
