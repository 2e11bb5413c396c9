//! `funnelrt run` (controller and plant as two processes) of B-mismatch with every controller
//! behind the scenario's plant (the ff+lqr baseline included), and with ff+fb behind every plant
//! `--plant` offers (our plant and its variants, MuJoCo, a replayed recording; the Python A1
//! plant on A1): each completes, and the funnel controllers keep the error inside the funnel.
//!
//! The funnel claim is the law's when its loop runs: a free-running run under machine load can
//! leave it on the safe input (the plant held off past the controller's stale limit), which
//! the guarantee does not cover. So each funnel row also runs in lock-step (`--lock-step`, a
//! stale limit no stall reaches: the same two processes and wire, every state answered before
//! the next, samples equal to `funnelrt simulate`), where the margin is asserted on any load;
//! the free-running run's margin is asserted where its controller had at most
//! [`STALE_TOLERATED`] stale cycles (a disturbance the law cannot cause), else said on stderr.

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

/// The stale threshold of the lock-step twins (periods): beyond any stall of the machine, so
/// that the controller never switches to its stale behaviour, which depends on the wall clock.
const NEVER_STALE: &str = "100000";

/// The lock-step twin of a funnel row (`extra` as the free-running run's): it completes with
/// every state answered by the law (no stale cycle) and keeps the error inside the funnel.
/// No timing enters it, so it is asserted whatever the load. Returns the run.
fn check_lock_step(scenario: &Path, name: &str, what: &str, extra: &[&str]) -> Run {
    let mut args = extra.to_vec();
    args.extend(["--lock-step", "--stale-periods", NEVER_STALE]);
    let r = run(scenario, &format!("{name}-lock-step"), &args);
    assert_eq!(
        r.summary["completed"], true,
        "{what} lock-step: {}",
        r.summary
    );
    let margin = r.summary["min_margin"].as_f64().unwrap();
    let stale = r.controller["stale_cycles"].as_u64().unwrap();
    println!(
        "{what} lock-step: max_e {} min_margin {margin}",
        r.summary["max_e"]
    );
    assert_eq!(stale, 0, "{what} lock-step: stale cycles");
    assert!(
        margin > 0.0,
        "{what} lock-step left the funnel: min margin {margin}"
    );
    r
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
        let funnel = matches!(choice, ControllerChoice::Fb | ControllerChoice::FfFb);
        let what = format!("b-mismatch {choice}");
        check(&r, &what, funnel);
        if funnel {
            let name = choice.name().replace('+', "");
            check_lock_step(&scenario, &name, &what, &["--controller", choice.name()]);
        }
    }
}

#[test]
fn run_completes_b_mismatch_ff_fb_behind_every_plant_and_stays_in_the_funnel() {
    let dir = common::out_dir("run_plants");
    let scenario = common::with_horizon("b-mismatch.toml", HORIZON, &dir);
    for plant in ["scenario", "nominal", "perturbed", "disturbed", "noisy"] {
        let args = ["--controller", "ff+fb", "--plant", plant];
        let r = run(&scenario, plant, &args);
        let what = format!("b-mismatch ff+fb --plant {plant}");
        check(&r, &what, true);
        let twin = check_lock_step(&scenario, plant, &what, &args);
        if plant == "perturbed" {
            // A noise-free recording: replayed, the controller sees what it saw. The replay's
            // states are the recording's, so their margin is the recorded run's: the lock-step
            // twin's recording, which held the funnel on any load.
            let replay = format!("replay:{}", twin.dir.join("plant.csv").display());
            let args = ["--controller", "ff+fb", "--plant", &replay];
            let rr = run(&scenario, "replay", &args);
            let what = "b-mismatch ff+fb --plant replay";
            check(&rr, what, true);
            check_lock_step(&scenario, "replay", what, &args);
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
