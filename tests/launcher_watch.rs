//! The launcher watches its children: when the plant is SIGKILLed mid-run it says so at once
//! with the cause, ends the controller a few periods later instead of letting it run on in
//! safe mode to its cycle limit, and summary.json's `error` names the cause.

mod common;

use std::io::Read as _;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use funnelrt_shared::msg::{ControllerTelemetry, NO_SEQ};
use funnelrt_shared::services::{self, Latest};

/// The pid of the child of `parent` whose command line holds `role` as an argument.
fn child_with_role(parent: u32, role: &str) -> Option<i32> {
    let children =
        std::fs::read_to_string(format!("/proc/{parent}/task/{parent}/children")).ok()?;
    children.split_whitespace().find_map(|pid| {
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
        cmdline
            .split(|&b| b == 0)
            .any(|arg| arg == role.as_bytes())
            .then(|| pid.parse().ok())?
    })
}

#[test]
fn a_killed_plant_is_reported_at_once_with_its_cause_and_the_launcher_ends_the_controller() {
    let dir = common::out_dir("launcher_watch");
    let scenario = common::with_horizon("b-mismatch.toml", 30.0, &dir);
    let out = dir.join("run");
    let prefix = common::unique_prefix("launcher_watch");
    let mut launcher = Command::new(common::funnelrt_bin())
        .args(["run", scenario.to_str().unwrap(), "--out"])
        .arg(&out)
        .args(["--services", &prefix])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .expect("start the launcher");

    // Wait (bounded) until the controller answers plant states, as a monitor sees it.
    let node = services::create_node("launcher_watch_test").expect("node");
    let start = Instant::now();
    let mut answered = 0;
    while answered < 500 {
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the run never got going"
        );
        if let Ok(rx) = Latest::<ControllerTelemetry>::open_existing(&node, &prefix) {
            while answered < 500 && start.elapsed() < Duration::from_secs(120) {
                if let Ok(Some(s)) = rx.newest()
                    && s.state_seq != NO_SEQ
                {
                    answered += 1;
                }
                std::thread::sleep(Duration::from_micros(500));
            }
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    let plant = child_with_role(launcher.id(), "plant").expect("the launcher's plant process");
    // SAFETY: plain syscall on a grandchild of this test.
    unsafe { libc::kill(plant, libc::SIGKILL) };
    let killed = Instant::now();

    let ended = common::wait_bounded(&mut launcher, Duration::from_secs(28));
    let took = killed.elapsed();
    let mut stderr = String::new();
    launcher
        .stderr
        .take()
        .unwrap()
        .read_to_string(&mut stderr)
        .unwrap();
    common::say(&format!(
        "launcher_watch: the launcher exited {:.3} s after the plant's SIGKILL",
        took.as_secs_f64()
    ));
    assert!(!ended, "the run must fail when its plant was killed");
    // Generous bound (load delays the launcher's watch by seconds at most): the controller
    // would otherwise run on to the 30 s horizon, more than 28 s after the kill.
    assert!(
        took < Duration::from_secs(20),
        "launcher exited {took:?} after the kill"
    );
    // iceoryx2's "No config file was loaded" warning is silenced in every process (issue 28).
    assert!(!stderr.contains("No config file"), "{stderr}");
    let line = stderr
        .lines()
        .find(|l| l.contains("plant killed by SIGKILL at t = "))
        .unwrap_or_else(|| panic!("no cause line in the launcher's stderr:\n{stderr}"));
    assert!(line.contains("(cycle "), "{line}");
    let summary = common::json(&out.join("summary.json"));
    let error = summary["error"].as_str().unwrap_or_default();
    assert!(
        error.starts_with("plant killed by SIGKILL at t = "),
        "{summary}"
    );
    assert_eq!(summary["completed"], false);
}
