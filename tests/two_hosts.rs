//! `funnelrt run --two-hosts`: the controller and the plant on two test hosts (network
//! namespaces with their own /dev/shm, iceoryx2 root and, for the plant, a CLOCK_MONOTONIC
//! 1000 s ahead) joined by the zenoh bridge over a veth pair.
//! - B-mismatch ff+fb completes at 1 kHz inside the funnel, and the plant host's bridge
//!   estimates the controller host's clock within its own error bound (half the round trip);
//! - the link taken down for 0.3 s, and the plant host's bridge SIGKILLed and restarted 0.3 s
//!   later, each at plant time 1.5 s: the fault happened (≥ 250 periods on the plant's safe
//!   input from 1.5 s on), both sides go to their safe inputs within their timeouts, resume when
//!   the link is back, and the recordings hold every period;
//! - a dead bridge is named within 1 s; a SIGKILLed launcher leaves no namespace and no process
//!   behind within 1 s.
//!
//! Needs root (namespaces, veth, mounts): without it each test says so on stderr and fails
//! under CI=true.

mod common;

use std::path::Path;

use funnelrt_shared::msg::{NO_SEQ, PlantStatus};
use funnelrt_shared::signals::ControlStatus;

/// Defaults of `funnelrt controller` and `funnelrt plant` that the checks below rely on.
const STALE_PERIODS: usize = 3;
const STALE_GRACE_PERIODS: usize = 10;
const INPUT_TIMEOUT_PERIODS: usize = 5;
/// The fault window: from plant time 1.5 s of the 3 s run, 0.3 s long. The launcher starts it
/// when the run has reached that time (not a time after the launch, which a slow start under
/// load put after the run's end); the checks below fail if the fault missed the run.
const FAULT_AT_S: f64 = 1.5;
const LINK_FAULT: &str = "1.5,0.3";
/// Periods of the fault window at 1 kHz, and the share of them the plant must have spent on its
/// safe input for the fault to count as having happened (the input timeout comes off the
/// front).
const FAULT_PERIODS: usize = 300;
const FAULT_SAFE_PERIODS: usize = 250;
/// B-mismatch: 3 s at 1 kHz.
const STATES: usize = 3001;

/// The runs here each use both cores with SCHED_FIFO loops: one at a time.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn root() -> Result<(), String> {
    // SAFETY: plain syscall.
    if unsafe { libc::geteuid() } == 0 {
        Ok(())
    } else {
        Err("needs root (network namespaces, a veth pair, mounts)".into())
    }
}

/// Runs B-mismatch ff+fb with `--two-hosts` and `extra`; the output directory, or None when
/// skipped.
fn two_host_run(test: &str, extra: &[&str]) -> Option<std::path::PathBuf> {
    if !common::require(test, root()) {
        return None;
    }
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::out_dir(test);
    let mut args = vec!["--two-hosts", "--controller", "ff+fb"];
    args.extend_from_slice(extra);
    let ok = common::run_launcher_with(
        common::funnelrt_bin(),
        &common::scenario("b-mismatch.toml"),
        &dir,
        test,
        &args,
    );
    assert!(
        ok,
        "{test}: the two-host run failed (see {})",
        dir.display()
    );
    // The launcher removed its test hosts (the runs here are one at a time, and no other
    // test creates `frt*` namespaces).
    let left: Vec<String> = std::fs::read_dir("/run/netns")
        .map(|d| {
            d.flatten()
                .map(|e| e.file_name().to_string_lossy().into_owned())
                .filter(|n| n.starts_with("frt"))
                .collect()
        })
        .unwrap_or_default();
    assert!(left.is_empty(), "namespaces left behind: {left:?}");
    Some(dir)
}

/// Every period recorded on both sides, and the run complete.
fn assert_complete(dir: &Path) {
    let summary = common::json(&dir.join("summary.json"));
    assert_eq!(summary["completed"], true, "{summary}");
    assert_eq!(summary["samples"].as_u64(), Some(STATES as u64));
    let (_, plant_rows) = common::csv(&dir.join("plant.csv"));
    assert_eq!(plant_rows.len(), STATES, "plant.csv has every period");
    let controller = common::json(&dir.join("controller.json"));
    assert_eq!(controller["completed"], true, "{controller}");
}

#[test]
fn b_mismatch_ff_fb_completes_inside_the_funnel_across_two_hosts_without_a_shared_clock() {
    let Some(dir) = two_host_run("two_hosts_run", &[]) else {
        return;
    };
    assert_complete(&dir);
    let summary = common::json(&dir.join("summary.json"));
    let timing = common::json(&dir.join("timing.json"));
    let link = &timing["two_hosts"];
    // The plant host's estimate of (controller clock − plant clock) against the truth the test
    // hosts were built with: within half the round trip of the exchange it came from.
    let (estimate, truth) = (
        link["offset_estimate_ns"].as_i64().unwrap(),
        link["offset_true_ns"].as_i64().unwrap(),
    );
    assert_eq!(truth, -1_000_000_000_000);
    let bound_ns = link["offset_bound_us"].as_f64().unwrap() * 1e3;
    assert!(
        ((estimate - truth) as f64).abs() <= bound_ns + 1.0,
        "offset estimate {estimate} ns vs the true {truth} ns: beyond its bound {bound_ns} ns"
    );
    assert!(link["round_trip_p50_us"].as_f64().unwrap() > 0.0);
    // Every frame was accepted, none refused.
    for side in ["bridge_plant", "bridge_controller"] {
        for ch in link[side]["channels"].as_array().unwrap() {
            let refused: u64 = ch["rejected"]
                .as_object()
                .unwrap()
                .values()
                .map(|v| v.as_u64().unwrap())
                .sum();
            assert_eq!(refused, 0, "{side}: {ch}");
        }
    }
    let plant_state_sent = link["bridge_plant"]["channels"][0]["sent"]
        .as_u64()
        .unwrap();
    // Latest value: two states published within one poll interval (a plant catching up after
    // a late wake-up) cross as the newer one only; the rest all cross, the last one included
    // (the controller answered the horizon's end: `assert_complete`).
    let states = STATES as u64;
    let (header, rows) = common::csv(&dir.join("controller.csv"));
    let answered: std::collections::BTreeSet<u64> = common::column(&header, &rows, "state_seq")
        .iter()
        .filter_map(|s| s.parse().ok())
        .collect();
    // What crossed is what the controller answered: at most what the plant's bridge sent, and
    // the horizon's last state among it.
    assert!(
        plant_state_sent <= states && answered.len() as u64 <= plant_state_sent,
        "{plant_state_sent} of {states} states sent, {} answered",
        answered.len()
    );
    assert_eq!(
        answered.last(),
        Some(&(states - 1)),
        "the last state crossed"
    );
    let late = timing["late_inputs"].as_u64().unwrap();
    let controller = common::json(&dir.join("controller.json"));
    let stale = controller["stale_cycles"].as_u64().unwrap();
    // A poll thread delayed by the machine merges the states published meanwhile into the
    // newest (3-12 % of them in loaded runs here, with stale cycles on the controller's side):
    // on an undisturbed loop all but 1 % cross.
    if common::load_guard("two_hosts_run: states crossed", "stale cycles", stale, 0) {
        assert!(
            plant_state_sent >= states - states / 100,
            "{plant_state_sent} of {states} states crossed the link"
        );
    }
    // Inside the funnel: the true error (run.csv from the plant's state) never reached it.
    common::say(&format!(
        "two_hosts_run: round trip p50 {} us, p99 {} us; offset error {} ns (bound {} us); \
         late inputs {late}, min margin {}",
        link["round_trip_p50_us"],
        link["round_trip_p99_us"],
        estimate - truth,
        link["offset_bound_us"],
        summary["min_margin"]
    ));
    if common::load_guard("two_hosts_run: funnel", "stale cycles", stale, 0) {
        let margin = summary["min_margin"].as_f64().unwrap();
        assert!(margin > 0.0, "left the funnel: min margin {margin}");
    }
}

/// The periods of `plant.csv` on the safe input; asserts the plant never applied one input
/// longer than its timeout after it had read it first (both read times on its own clock).
fn check_plant_goes_safe_within_its_timeout(dir: &Path) -> usize {
    let (h, rows) = common::csv(&dir.join("plant.csv"));
    let status = common::column(&h, &rows, "status");
    let input_seq = common::column(&h, &rows, "input_seq");
    let read = common::column(&h, &rows, "input_read_ns");
    let timeout_ns = INPUT_TIMEOUT_PERIODS as i64 * 1_000_000;
    let mut first: Option<(&str, i64)> = None;
    let mut safe = 0;
    for ((s, i), r) in status.iter().zip(&input_seq).zip(&read) {
        let s: u32 = s.parse().unwrap();
        let r: i64 = r.parse().unwrap();
        if s & PlantStatus::SAFE_INPUT.0 != 0 {
            safe += 1;
            first = None;
            continue;
        }
        match first {
            Some((seq, at)) if seq == *i => assert!(
                r - at <= timeout_ns,
                "the plant applied input {i} {} us after it read it first, beyond its timeout",
                (r - at) / 1000
            ),
            _ => first = Some((i, r)),
        }
    }
    safe
}

/// Asserts the controller went stale within its stale periods each time the state stopped,
/// and resumed; the stale episodes.
fn check_controller_goes_safe_and_resumes(dir: &Path) -> usize {
    let (h, rows) = common::csv(&dir.join("controller.csv"));
    let status = common::column(&h, &rows, "status");
    let state_seq = common::column(&h, &rows, "state_seq");
    let no_seq = NO_SEQ.to_string();
    let mut same = 0;
    let mut last = "";
    for (s, q) in status.iter().zip(&state_seq) {
        let s = ControlStatus(s.parse().unwrap());
        if s.contains(ControlStatus::STALE_MEASUREMENT) || *q == no_seq {
            same = 0;
            continue;
        }
        same = if *q == last { same + 1 } else { 1 };
        last = q;
        assert!(
            same <= STALE_PERIODS + 1,
            "the controller answered state {q} for {same} cycles without going stale"
        );
    }
    let controller = common::json(&dir.join("controller.json"));
    let episodes = controller["stale_episodes"].as_array().unwrap();
    for ep in episodes {
        assert!(
            ep["recovered_cycle"].is_u64(),
            "the state never came back: {ep}"
        );
    }
    // The open-loop grace, then the safe input: both happened in an outage this long.
    assert!(
        controller["open_loop_cycles"].as_u64().unwrap() as usize
            <= STALE_GRACE_PERIODS * episodes.len()
    );
    episodes.len()
}

/// The plant's longest stretch on the safe input, from `plant.csv`: its first period's plant
/// time (s), its length in periods, and the outage it belongs to (ms): from the last new input
/// the plant read before it to the first new input after it.
struct Outage {
    safe_from_s: f64,
    safe_periods: usize,
    outage_ms: f64,
}

fn longest_outage(dir: &Path) -> Outage {
    let (h, rows) = common::csv(&dir.join("plant.csv"));
    let status = common::column(&h, &rows, "status");
    let input_seq = common::column(&h, &rows, "input_seq");
    let t = common::column(&h, &rows, "t_ns");
    let safe: Vec<bool> = status
        .iter()
        .map(|s| s.parse::<u32>().unwrap() & PlantStatus::SAFE_INPUT.0 != 0)
        .collect();
    let (mut best, mut start) = ((0, 0), None);
    for (i, &s) in safe.iter().chain([&false]).enumerate() {
        match (s, start) {
            (true, None) => start = Some(i),
            (false, Some(a)) => {
                if i - a > best.1 - best.0 {
                    best = (a, i);
                }
                start = None;
            }
            _ => {}
        }
    }
    let (a, b) = best;
    let secs = |i: usize| t[i].parse::<f64>().unwrap() / 1e9;
    // The last new input before the stretch, and the first period after it (on a new input).
    let last_new = (1..a.max(1))
        .rev()
        .find(|&i| input_seq[i] != input_seq[i - 1])
        .unwrap_or(0);
    let back = b.min(t.len() - 1);
    Outage {
        safe_from_s: secs(a),
        safe_periods: b - a,
        outage_ms: (secs(back) - secs(last_new)) * 1e3,
    }
}

/// Asserts that the scheduled fault really happened in the run: a stretch of at least
/// [`FAULT_SAFE_PERIODS`] periods on the plant's safe input, beginning after the window's
/// plant time, and `timing.json` saying when it began. A fault the run missed fails here.
fn check_the_fault_happened(test: &str, dir: &Path, fault: &str) -> Outage {
    let outage = longest_outage(dir);
    let timing = common::json(&dir.join("timing.json"));
    let began = timing["two_hosts"]["faults"][fault]["began_at_plant_t_s"].as_f64();
    common::say(&format!(
        "{test}: fault began at plant time {began:?} s; longest safe stretch {} periods from \
         t = {:.3} s; outage {:.1} ms (last new input to the next)",
        outage.safe_periods, outage.safe_from_s, outage.outage_ms
    ));
    let began = began.unwrap_or_else(|| panic!("{test}: the fault never began: {timing}"));
    assert!(
        began >= FAULT_AT_S,
        "began at plant time {began} s, before the window's {FAULT_AT_S} s"
    );
    assert!(
        outage.safe_periods >= FAULT_SAFE_PERIODS,
        "the fault did not happen in the run: the longest stretch on the safe input was {} \
         periods (a {FAULT_PERIODS}-period fault gives at least {FAULT_SAFE_PERIODS})",
        outage.safe_periods
    );
    assert!(
        outage.safe_from_s >= FAULT_AT_S,
        "the safe stretch began at t = {} s, before the fault",
        outage.safe_from_s
    );
    outage
}

fn check_fault_run(test: &str, dir: &Path) {
    assert_complete(dir);
    let safe = check_plant_goes_safe_within_its_timeout(dir);
    let episodes = check_controller_goes_safe_and_resumes(dir);
    let timing = common::json(&dir.join("timing.json"));
    let plant = common::json(&dir.join("plant.json"));
    common::say(&format!(
        "{test}: plant safe periods {safe}, controller stale episodes {episodes}, aged inputs \
         {}, aged states {}",
        plant["aged_inputs"],
        common::json(&dir.join("controller.json"))["aged_states"]
    ));
    assert!(safe > INPUT_TIMEOUT_PERIODS, "the plant never went safe");
    assert!(episodes >= 1, "the controller never went stale");
    // It resumed: law cycles after the last episode and the plant back on controller inputs.
    let (h, rows) = common::csv(&dir.join("plant.csv"));
    let status = common::column(&h, &rows, "status");
    let tail_ok = status[status.len() - 200..]
        .iter()
        .filter(|s| s.parse::<u32>().unwrap() & PlantStatus::SAFE_INPUT.0 == 0)
        .count();
    assert!(
        tail_ok >= 150,
        "the plant did not resume: {tail_ok} of the last 200 periods on controller inputs"
    );
    assert!(timing["two_hosts"]["round_trip_p50_us"].as_f64().is_some());
}

#[test]
fn the_link_down_for_300_ms_makes_both_sides_go_safe_and_the_run_resumes() {
    let Some(dir) = two_host_run("two_hosts_link_down", &["--link-down", LINK_FAULT]) else {
        return;
    };
    check_fault_run("two_hosts_link_down", &dir);
    let outage = check_the_fault_happened("two_hosts_link_down", &dir, "link_down");
    check_the_round_trip_is_not_poisoned("two_hosts_link_down", &dir);
    check_the_outage_costs_no_more_than_the_link_down("two_hosts_link_down", &dir, &outage);
}

/// What an outage may cost beyond the link's downtime: the plant's input timeout, the
/// bridges' probe period and a few periods of both loops.
const OUTAGE_SLACK_MS: f64 = 50.0;

/// Controller wake-ups later than this (ms) say the machine starved the run's processes,
/// bridges included (a link-down makes the controller's states stale, never its wake-ups
/// late).
const STARVED_WAKE_MS: f64 = 50.0;

/// The outage the plant saw (last new input to the next) is at most the link's real downtime
/// (`lasted_s`, from `ip link set down` done to `up` done) plus [`OUTAGE_SLACK_MS`]: the
/// bridges reconnect at once (docs/faults.md section 7), not at TCP's or the neighbour
/// table's next retry (630 ms for a 300 ms downtime before). Asserted unless the machine
/// starved the run (controller wake-ups more than [`STARVED_WAKE_MS`] late).
fn check_the_outage_costs_no_more_than_the_link_down(test: &str, dir: &Path, outage: &Outage) {
    let timing = common::json(&dir.join("timing.json"));
    let lasted_ms = timing["two_hosts"]["faults"]["link_down"]["lasted_s"]
        .as_f64()
        .expect("lasted_s of the link-down")
        * 1e3;
    let (h, rows) = common::csv(&dir.join("controller.csv"));
    let wake = common::column(&h, &rows, "wake_ns");
    let deadline = common::column(&h, &rows, "deadline_ns");
    let starved = wake
        .iter()
        .zip(&deadline)
        .filter_map(|(w, d)| Some(w.parse::<f64>().ok()? - d.parse::<f64>().ok()?))
        .filter(|late| *late > STARVED_WAKE_MS * 1e6)
        .count() as u64;
    common::say(&format!(
        "{test}: link down for {lasted_ms:.1} ms cost an outage of {:.1} ms; link resets by the \
         bridges: controller {}, plant {}",
        outage.outage_ms,
        common::json(&dir.join("bridge-controller.json"))["link_resets"],
        common::json(&dir.join("bridge-plant.json"))["link_resets"],
    ));
    if common::load_guard(
        &format!("{test}: outage at most the downtime + {OUTAGE_SLACK_MS} ms"),
        &format!("controller wake-ups more than {STARVED_WAKE_MS} ms late"),
        starved,
        0,
    ) {
        assert!(
            outage.outage_ms <= lasted_ms + OUTAGE_SLACK_MS,
            "a {lasted_ms:.1} ms link-down cost an outage of {:.1} ms (more than {OUTAGE_SLACK_MS} \
             ms beyond it)",
            outage.outage_ms
        );
    }
}

/// The bridges' round-trip figures are the link's, not the outage's: the plant host's bridge
/// saw the silence (at least 20 of its 10 ms pings held by it, left out of the figures), and
/// the p99 of the rest stays below 50 ms — a sixth of the outage; with the held pings in it
/// was the outage's own ~555 ms (issue 27).
fn check_the_round_trip_is_not_poisoned(test: &str, dir: &Path) {
    let link = &common::json(&dir.join("timing.json"))["two_hosts"];
    let held = link["clock_exchanges_held_by_outage"].as_u64().unwrap();
    let p99 = link["round_trip_p99_us"].as_f64().unwrap();
    common::say(&format!(
        "{test}: round trip p50 {} us, p99 {p99} us; {} outage(s) of the link, longest {} ms, \
         {held} pings held by it",
        link["round_trip_p50_us"], link["clock_outages"], link["clock_longest_silence_ms"]
    ));
    assert!(
        link["clock_outages"].as_u64().unwrap() >= 1 && held >= 20,
        "the plant host's bridge did not see the outage: {link}"
    );
    assert!(
        p99 < 50_000.0,
        "round trip p99 {p99} us: poisoned by the outage"
    );
}

#[test]
fn a_killed_bridge_makes_both_sides_go_safe_and_a_restarted_one_resumes_the_run() {
    let Some(dir) = two_host_run("two_hosts_bridge_kill", &["--kill-bridge", LINK_FAULT]) else {
        return;
    };
    check_fault_run("two_hosts_bridge_kill", &dir);
    check_the_fault_happened("two_hosts_bridge_kill", &dir, "bridge_kill");
    let timing = common::json(&dir.join("timing.json"));
    assert_eq!(timing["two_hosts"]["bridge_starts"], 3);
}

/// The pid of the launcher's bridge child of `role` (`--role controller` or `--role plant`),
/// from /proc, waiting for it at most 60 s.
fn bridge_pid(launcher: &std::process::Child, role: &str) -> i32 {
    launcher_child(launcher, |args| {
        args.get(1) == Some(&b"bridge".as_slice())
            && args
                .windows(2)
                .any(|w| w == [b"--role".as_slice(), role.as_bytes()])
    })
}

/// The pid of the launcher's child running `funnelrt <subcommand>`, waiting at most 60 s.
fn child_pid(launcher: &std::process::Child, subcommand: &str) -> i32 {
    launcher_child(launcher, |args| args.get(1) == Some(&subcommand.as_bytes()))
}

/// The pid of the launcher's first child whose arguments satisfy `is`, from /proc, waiting for
/// it at most 60 s.
fn launcher_child(launcher: &std::process::Child, is: impl Fn(&[&[u8]]) -> bool) -> i32 {
    let children = format!("/proc/{0}/task/{0}/children", launcher.id());
    let until = std::time::Instant::now() + std::time::Duration::from_secs(60);
    loop {
        for pid in std::fs::read_to_string(&children)
            .unwrap_or_default()
            .split_whitespace()
        {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
            if is(&args) {
                return pid.parse().unwrap();
            }
        }
        assert!(
            std::time::Instant::now() < until,
            "the launcher's child never appeared"
        );
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// SIGKILL of the controller host's bridge outside any fault schedule, once the run has
/// answered 1 s of plant time: the launcher names it on stderr (the bridge and its end) within
/// 1 s — measured from the kill to the line, polled every 5 ms — ends both processes, still
/// records the run, and exits 1 (the run did not complete). Before (issue 27) a dead bridge
/// went unnoticed: the controller ran stale to its cycle limit and the launcher exited 37.6 s
/// later.
#[test]
fn a_dead_bridge_is_named_within_1_s_and_ends_the_run() {
    let Some(Launched {
        _one,
        mut run,
        out,
        stderr,
    }) = launch("two_hosts_dead_bridge", &[])
    else {
        return;
    };
    // The run's progress, not a sleep: both bridges, the controller and the plant running.
    let pid = bridge_pid(&run, "controller");
    bridge_pid(&run, "plant");
    child_pid(&run, "controller");
    child_pid(&run, "plant");
    // SAFETY: plain syscall on a child of the launcher this test started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let killed = std::time::Instant::now();
    let line = "the controller host's bridge killed by SIGKILL";
    while !std::fs::read_to_string(&stderr)
        .unwrap_or_default()
        .contains(line)
    {
        assert!(
            killed.elapsed() < std::time::Duration::from_secs(1),
            "the dead bridge not named within 1 s:\n{}",
            std::fs::read_to_string(&stderr).unwrap_or_default()
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    println!(
        "dead bridge named {:.0} ms after the kill",
        killed.elapsed().as_secs_f64() * 1e3
    );
    let code = common::wait_bounded_code(&mut run, std::time::Duration::from_secs(60));
    let said = std::fs::read_to_string(&stderr).unwrap();
    println!("exit {code:?}; launcher said:\n{said}");
    assert_eq!(code, Some(1), "a run whose bridge died did not complete");
    assert!(
        killed.elapsed() < std::time::Duration::from_secs(15),
        "the run went on after its bridge died"
    );
    let summary = common::json(&out.join("summary.json"));
    assert_eq!(summary["completed"], false);
    assert!(
        summary["error"].as_str().is_some_and(|e| e.contains(line)),
        "the failure names the bridge: {}",
        summary["error"]
    );
}

/// A `--two-hosts` launcher a test started and does not wait for: one at a time, its output
/// directory and the file its stderr goes to.
struct Launched {
    _one: std::sync::MutexGuard<'static, ()>,
    run: std::process::Child,
    out: std::path::PathBuf,
    stderr: std::path::PathBuf,
}

/// Starts `funnelrt run` of a 10 s B-mismatch ff+fb with `--two-hosts` and `extra` for `test`;
/// None when skipped (no root).
fn launch(test: &str, extra: &[&str]) -> Option<Launched> {
    if !common::require(test, root()) {
        return None;
    }
    let one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::out_dir(test);
    let scenario = common::with_horizon("b-mismatch.toml", 10.0, &dir);
    let (out, stderr) = (dir.join("out"), dir.join("stderr.txt"));
    let run = std::process::Command::new(common::funnelrt_bin())
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .args(["--services", &common::unique_prefix(test)])
        .args(["--two-hosts", "--controller", "ff+fb", "--wait", "sleep"])
        .args(extra)
        .stdin(std::process::Stdio::null())
        .stdout(std::process::Stdio::null())
        .stderr(std::fs::File::create(&stderr).unwrap())
        .spawn()
        .unwrap();
    Some(Launched {
        _one: one,
        run,
        out,
        stderr,
    })
}

/// Whether process `pid` still exists (a zombie counts as gone: it holds no namespace).
fn alive(pid: i32) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat")).is_ok_and(|s| {
        !s.rsplit(')')
            .next()
            .unwrap_or("")
            .trim_start()
            .starts_with('Z')
    })
}

/// SIGKILL of the `--two-hosts` launcher once all four processes and the hosts' reaper run:
/// within 1 s — measured from the kill, polled every 5 ms — no network namespace of that run
/// is left under /run/netns and none of its processes (both bridges, the controller, the plant,
/// the reaper) is alive. Before (issue 27) both namespaces and both bridges were still there
/// 46 s later; with the parent-death signal alone the processes ended but the namespaces stayed
/// until the next `--two-hosts` run. The 1 s is asserted where starting one `ip` process took
/// at most 100 ms just before the kill (the reaper's work is a few of those; a loaded machine
/// says so on stderr), and 10 s always.
#[test]
fn a_killed_launcher_leaves_no_namespace_and_no_process_within_1_s() {
    let Some(Launched { _one, mut run, .. }) = launch("two_hosts_killed_launcher", &["--no-rt"])
    else {
        return;
    };
    let launcher = run.id();
    // The run's progress, not a sleep: the reaper, both bridges, the controller and the plant.
    let pids = [
        launcher_child(&run, |args| args.contains(&b"funnelrt-reaper".as_slice())),
        bridge_pid(&run, "controller"),
        bridge_pid(&run, "plant"),
        child_pid(&run, "controller"),
        child_pid(&run, "plant"),
    ];
    let namespaces = [format!("frt{launcher}c"), format!("frt{launcher}p")]
        .map(|n| std::path::Path::new("/run/netns").join(n));
    assert!(
        namespaces.iter().all(|n| n.exists()),
        "the run's hosts exist before the kill: {namespaces:?}"
    );
    let probe = std::time::Instant::now();
    let listed = std::process::Command::new("ip")
        .args(["netns", "list"])
        .output()
        .is_ok_and(|o| o.status.success());
    let probe_ms = probe.elapsed().as_millis() as u64;
    assert!(listed, "`ip netns list` runs");
    run.kill().unwrap();
    let killed = std::time::Instant::now();
    let _ = run.wait();
    let left = || {
        let ns: Vec<_> = namespaces.iter().filter(|n| n.exists()).collect();
        let procs: Vec<_> = pids.iter().filter(|&&p| alive(p)).collect();
        (!ns.is_empty() || !procs.is_empty()).then(|| format!("{ns:?}, pids {procs:?}"))
    };
    while let Some(what) = left() {
        assert!(
            killed.elapsed() < std::time::Duration::from_secs(10),
            "10 s after the launcher's SIGKILL still left: {what}"
        );
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    let gone_ms = killed.elapsed().as_secs_f64() * 1e3;
    println!(
        "launcher SIGKILLed: its namespaces and processes gone {gone_ms:.0} ms later (one `ip` \
         took {probe_ms} ms before the kill)"
    );
    if common::load_guard(
        "two_hosts: hosts gone within 1 s of the launcher's SIGKILL",
        "ms to start one `ip` process",
        probe_ms,
        100,
    ) {
        assert!(gone_ms < 1000.0, "gone only {gone_ms:.0} ms after the kill");
    }
}
