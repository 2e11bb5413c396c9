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
