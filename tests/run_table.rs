//! The feedforward table of a real-time run is solved once, by the launcher, and handed to both
//! processes as a file; the plant process never solves it.

mod common;

use std::time::Duration;

#[test]
fn the_plant_started_alone_refuses_a_feedforward_start_without_a_table_file() {
    let scenario = common::scenario("b-nominal.toml");
    let out = common::funnelrt(&["plant", scenario.to_str().unwrap(), "--no-rt"]);
    assert_eq!(out.status.code(), Some(1));
    let err = common::text(&out.stderr);
    assert!(
        err.contains("b-nominal.toml") && err.contains("--table"),
        "the refusal names the file and the option: {err}"
    );
}

#[test]
fn run_of_b_nominal_solves_the_table_once_and_both_processes_read_that_file() {
    let dir = common::out_dir("run_table");
    let prefix = common::unique_prefix("run_table");
    let scenario = common::with_horizon("b-nominal.toml", 0.5, &dir);
    let log = dir.join("stderr.txt");
    let mut run = std::process::Command::new(common::funnelrt_bin())
        .args(["run", scenario.to_str().unwrap(), "--controller", "fb"])
        .arg("--out")
        .arg(dir.join("out"))
        .args(["--services", &prefix, "--wait", "sleep", "--no-rt"])
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&log).unwrap())
        .spawn()
        .unwrap();
    assert!(
        common::wait_bounded(&mut run, Duration::from_secs(120)),
        "funnelrt run failed"
    );
    let err = std::fs::read_to_string(&log).unwrap();
    assert_eq!(
        err.matches("solved the feedforward table once").count(),
        1,
        "the launcher solves it once: {err}"
    );
    assert!(
        !err.contains("solving the feedforward table here"),
        "the controller read the launcher's table: {err}"
    );
    assert!(dir.join("out/feedforward.fft").is_file());
    assert_eq!(
        common::json(&dir.join("out/summary.json"))["completed"],
        true
    );
}

#[test]
fn run_of_a2_starts_the_plant_process_on_the_state_simulate_starts_from() {
    // A2's [plant] initial = feedforward: the table's state at t = 0 is not at rest (the BVP
    // horizon begins before the motion). Through `funnelrt run` the plant process reads it from
    // the launcher's --table file; `simulate` solves the table in-process: same first state.
    let dir = common::out_dir("run_table_a2");
    let scenario = common::with_horizon("a2.toml", 3.0, &dir);
    assert!(
        common::run_launcher(
            &scenario,
            &dir.join("rt"),
            "run_table_a2",
            &["--controller", "ff", "--no-rt"]
        ),
        "funnelrt run failed"
    );
    let sim = common::funnelrt(&[
        "simulate",
        scenario.to_str().unwrap(),
        "--controller",
        "ff",
        "--out",
        dir.join("sim").to_str().unwrap(),
    ]);
    assert!(sim.status.success(), "{}", common::text(&sim.stderr));
    let (ph, prow) = common::csv(&dir.join("rt/plant.csv"));
    let (sh, srow) = common::csv(&dir.join("sim/run.csv"));
    for name in ["q1", "q2", "v1", "v2"] {
        let rt: f64 = common::column(&ph, &prow, name)[0].parse().unwrap();
        let sim: f64 = common::column(&sh, &srow, name)[0].parse().unwrap();
        assert_eq!(rt, sim, "{name}(0): run {rt}, simulate {sim}");
        assert!(rt != 0.0, "{name}(0) is the table's state, not rest");
    }
}
