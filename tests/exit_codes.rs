//! Exit codes that mean something (README, "Exit codes"): 0 only for a run that completed and
//! held the funnel, 3 for one that completed but left it, with one line that says when and by
//! how much — for `simulate` and for `run`.

mod common;

use common::{funnelrt, text};

/// The "left the funnel" line's time, from stderr.
fn left_at(stderr: &str) -> f64 {
    let line = stderr
        .lines()
        .find(|l| l.contains("the run completed but left the funnel"))
        .unwrap_or_else(|| panic!("no line about the funnel:\n{stderr}"));
    line.split("left the funnel at t = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no time in: {line}"))
}

#[test]
fn simulate_exits_3_with_the_time_for_an_open_loop_run_that_left_the_funnel_and_0_for_one_that_held()
 {
    let dir = common::out_dir("exit_codes_simulate");
    // A1 with the feedforward alone leaves its funnel (docs/results.md: min margin -9).
    let left = funnelrt(&[
        "simulate",
        "scenarios/a1.toml",
        "--controller",
        "ff",
        "--out",
        dir.join("a1").to_str().unwrap(),
    ]);
    let stderr = text(&left.stderr);
    assert_eq!(left.status.code(), Some(3), "{stderr}");
    let summary = common::json(&dir.join("a1/summary.json"));
    let first_exit = summary["first_exit"]
        .as_f64()
        .expect("summary names the exit");
    assert!((left_at(&stderr) - first_exit).abs() < 1e-3, "{stderr}");
    // A2 with the feedforward alone holds it (min margin +1.000).
    let held = funnelrt(&[
        "simulate",
        "scenarios/a2.toml",
        "--controller",
        "ff",
        "--out",
        dir.join("a2").to_str().unwrap(),
    ]);
    assert_eq!(held.status.code(), Some(0), "{}", text(&held.stderr));
    assert!(!text(&held.stderr).contains("left the funnel"));
}

#[test]
fn run_exits_3_when_the_real_time_run_completed_but_left_the_funnel() {
    let dir = common::out_dir("exit_codes_run");
    let scenario = common::with_horizon("b-mismatch.toml", 2.0, &dir);
    let out = dir.join("out");
    let prefix = common::unique_prefix("exit_codes_run");
    let mut run = common::start_launcher(
        common::funnelrt_bin(),
        &scenario,
        &out,
        &prefix,
        &["--controller", "none", "--no-rt", "--wait", "sleep"],
    );
    let code = common::wait_bounded_code(&mut run, std::time::Duration::from_secs(120));
    let summary = common::json(&out.join("summary.json"));
    assert!(summary["first_exit"].is_number(), "{summary}");
    if summary["completed"] == true {
        assert_eq!(code, Some(3), "completed, left the funnel: {summary}");
    } else {
        // Under heavy load the controller has been seen to stop answering the plant's late
        // states (refused as aged) and end at its cycle limit: then the run did not complete,
        // which is exit 1, and exit 3 is not shown by this run.
        assert_eq!(code, Some(1), "did not complete: {summary}");
        common::say(&format!(
            "exit_codes: the run did not complete ({}), exit 3 not checked",
            summary["error"]
        ));
        assert!(!common::in_ci(), "the run must complete under CI");
    }
}
