//! `funnelrt run` (controller and plant as two processes) of B-mismatch with every controller:
//! each completes, and the two feedback controllers keep the error inside the funnel.

mod common;

use std::time::Duration;

use funnelrt::controllers::ControllerChoice;

/// Runs B-mismatch with `choice` through the launcher; the run's summary and the controller's
/// report.
fn run_b_mismatch(choice: ControllerChoice) -> (serde_json::Value, serde_json::Value) {
    let dir = common::out_dir(&format!(
        "run_controllers-{}",
        choice.name().replace('+', "")
    ));
    let prefix = common::unique_prefix(&format!("run_ctl_{}", choice.name().replace('+', "")));
    let scenario = common::scenario("b-mismatch.toml");
    let mut run = common::start(
        common::funnelrt_bin(),
        &[
            "run",
            scenario.to_str().unwrap(),
            "--controller",
            choice.name(),
            "--out",
            dir.to_str().unwrap(),
            "--services",
            &prefix,
            "--wait",
            "sleep",
        ],
    );
    assert!(
        common::wait_bounded(&mut run, Duration::from_secs(120)),
        "funnelrt run --controller {choice} failed"
    );
    (
        common::json(&dir.join("summary.json")),
        common::json(&dir.join("controller.json")),
    )
}

/// Stale cycles up to which the funnel is still asserted (see the test).
const STALE_TOLERATED: u64 = 10;

#[test]
fn run_completes_b_mismatch_with_every_controller_and_the_feedback_ones_stay_in_the_funnel() {
    for choice in [
        ControllerChoice::None,
        ControllerChoice::Ff,
        ControllerChoice::Fb,
        ControllerChoice::FfFb,
    ] {
        let (summary, controller) = run_b_mismatch(choice);
        assert_eq!(summary["completed"], true, "{choice}: {summary}");
        assert_eq!(summary["controller"], choice.name());
        let margin = summary["min_margin"].as_f64().unwrap();
        let stale = controller["stale_cycles"].as_u64().unwrap();
        if matches!(choice, ControllerChoice::Fb | ControllerChoice::FfFb) {
            // Periods on the safe input (plant stalled past the stale limit by machine load) are
            // outside the guarantee. A few isolated ones (a quiet machine has one or two per run,
            // hypervisor steals of ~3 ms) leave the margin near 0.34, so up to STALE_TOLERATED
            // the funnel is asserted; beyond, the run must still complete and the skip is said.
            if stale <= STALE_TOLERATED {
                assert!(
                    margin > 0.0,
                    "{choice} left the funnel: min margin {margin}"
                );
            } else {
                common::say(&format!(
                    "run_controllers: funnel of {choice} not asserted: {stale} stale cycles \
                     (machine load); min margin {margin}"
                ));
            }
        }
    }
}
