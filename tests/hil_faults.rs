//! Faults of the two-process loop and their defined outcomes, with the real binaries over
//! iceoryx2 (each test with service names of its own):
//! - the plant is SIGKILLed: the controller goes safe within a few periods and says so; a
//!   restarted plant resumes without anyone cleaning /dev/shm;
//! - the controller is SIGKILLed: the plant applies the safe input within its timeout; a
//!   restarted controller takes over again;
//! - garbage on the state channel (NaN, wrong schema version, wrong dimension, out of range,
//!   sequence going backwards) is rejected, counted and never used;
//! - a second publisher floods the state and the input channel with NaN from before the plant
//!   starts to the end of the run: the controller and the plant still take each other's
//!   samples every cycle, the floods are counted as rejects by reason.

mod common;

use std::time::Duration;

use funnelrt_plant_process::{PlantLog, read_plant_csv};
use funnelrt_shared::model::Vector;
use funnelrt_shared::msg::{ControlInput, NO_SEQ, PlantStatus, StateMsg};
use funnelrt_shared::realtime;
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::services::{self, Sender};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;

const PERIOD_NS: i64 = 1_000_000;

/// The tests here each pin two processes to cores 0 and 1: one at a time, so that they do not
/// make each other late.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner())
}

fn sleep_ms(ms: u64) {
    std::thread::sleep(Duration::from_millis(ms));
}

fn plant_log(dir: &std::path::Path) -> PlantLog<5, 2> {
    read_plant_csv(std::io::BufReader::new(
        std::fs::File::open(dir.join("plant.csv")).unwrap(),
    ))
    .unwrap()
}

#[test]
fn killing_the_plant_makes_the_controller_go_safe_within_a_few_periods_and_a_restarted_plant_resumes()
 {
    let _one = exclusive();
    let dir = common::out_dir("hil_kill_plant");
    let scenario = common::scenario("b-mismatch.toml");
    let scenario = scenario.to_str().unwrap();
    let prefix = common::unique_prefix("kill_plant");
    let (ctrl_dir, p1_dir, p2_dir) = (
        dir.join("controller"),
        dir.join("plant1"),
        dir.join("plant2"),
    );
    let ctrl_args = [
        scenario,
        "--controller",
        "ff+fb",
        "--services",
        &prefix,
        "--out",
        ctrl_dir.to_str().unwrap(),
        "--stale-periods",
        "3",
        // The safe input at once: this test checks it from the first stale cycle on (the
        // open-loop grace period has a test of its own, tests/hil_stale_grace.rs).
        "--stale-grace-periods",
        "0",
        "--max-seconds",
        "30",
    ];
    let mut controller = common::start(common::controller_bin(), &ctrl_args);
    let plant_args = |out: &std::path::Path| {
        vec![
            scenario.to_owned(),
            "--services".into(),
            prefix.clone(),
            "--out".into(),
            out.to_str().unwrap().to_owned(),
        ]
    };
    let args1 = plant_args(&p1_dir);
    let mut plant1 = common::start(
        common::plant_bin(),
        &args1.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    // The kill once the controller answers the first plant (the table is solved at the
    // controller's start: a fixed sleep came before the first session on a loaded machine).
    common::wait_for_plant_time(&prefix, 1.0);
    common::signal(&plant1, libc::SIGKILL);
    let _ = plant1.wait();
    sleep_ms(300);
    let args2 = plant_args(&p2_dir);
    let mut plant2 = common::start(
        common::plant_bin(),
        &args2.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    assert!(
        common::wait_bounded(&mut plant2, Duration::from_secs(60)),
        "the restarted plant did not complete its horizon"
    );
    assert!(
        common::wait_bounded(&mut controller, Duration::from_secs(60)),
        "the controller did not complete"
    );

    let report = common::json(&ctrl_dir.join("controller.json"));
    let episodes = report["stale_episodes"].as_array().unwrap();
    assert_eq!(
        report["plant_sessions"], 2,
        "the restarted plant is a new session"
    );
    assert!(
        !episodes.is_empty(),
        "the controller reported the dead plant"
    );
    // The kill is the longest episode (a plant that is merely late under load can cause short
    // ones; they are reported too).
    let length = |e: &serde_json::Value| {
        e["recovered_cycle"].as_u64().unwrap_or(u64::MAX) - e["detected_cycle"].as_u64().unwrap()
    };
    let first = episodes.iter().max_by_key(|e| length(e)).unwrap();
    let detected_after = (first["detected_at"].as_i64().unwrap()
        - first["last_state_stamp"].as_i64().unwrap()) as f64
        / PERIOD_NS as f64;
    println!(
        "plant killed after state {}: controller safe {detected_after:.2} periods after that \
         state was published (cycle {}), resumed at cycle {}; {} stale cycles, {} episodes in \
         all",
        first["last_state_seq"],
        first["detected_cycle"],
        first["recovered_cycle"],
        report["stale_cycles"],
        episodes.len()
    );
    // Stale = older than 3 periods, checked at every deadline: the first deadline past
    // stamp + 3T catches it, so at most 4 periods (plus any deadline skipped in between).
    let skipped_allowance = report["deadline_misses"].as_f64().unwrap();
    assert!(
        detected_after <= 4.0 + skipped_allowance,
        "detected {detected_after} periods after the last state"
    );
    assert!(first["recovered_cycle"].is_u64(), "the controller resumed");

    // While stale, the controller commanded the safe input (0) with the feedback off.
    let (header, rows) = common::csv(&ctrl_dir.join("controller.csv"));
    let cycle = common::column(&header, &rows, "cycle");
    let status = common::column(&header, &rows, "status");
    let u1 = common::column(&header, &rows, "u1");
    let ufb1 = common::column(&header, &rows, "ufb1");
    let from = first["detected_cycle"].as_u64().unwrap();
    let to = first["recovered_cycle"].as_u64().unwrap();
    let mut stale_rows = 0;
    for i in 0..rows.len() {
        let c: u64 = cycle[i].parse().unwrap();
        if c >= from && c < to {
            stale_rows += 1;
            assert_eq!(status[i], "8", "STALE_MEASUREMENT at cycle {c}");
            assert_eq!(u1[i], "0", "safe input at cycle {c}");
            assert_eq!(ufb1[i], "0", "feedback off at cycle {c}");
        }
    }
    assert!(stale_rows > 0);

    // The restarted plant ran its whole horizon under control: inside the funnel again.
    let plant2 = common::json(&p2_dir.join("plant.json"));
    assert_eq!(plant2["completed"], true);
    let log = plant_log(&p2_dir);
    let rows = log.rows();
    let controlled = rows.iter().filter(|r| r.input_seq != NO_SEQ).count();
    let answered = rows
        .iter()
        .filter(|r| r.answered_state_seq == r.seq)
        .count();
    println!(
        "restarted plant: {controlled} of {} periods held a controller input ({answered} the \
         answer to their own state)",
        rows.len()
    );
    assert!(
        controlled * 2 > rows.len(),
        "the controller drives the new plant"
    );
    // And it tracks as well as a fresh run: inside the funnel.
    let sc = Scenario::load(common::scenario("b-mismatch.toml")).unwrap();
    let System::FiveBar { model, rest, .. } = &sc.system else {
        panic!("five-bar")
    };
    let reference = sc.reference(funnelrt_shared::scenario::rest_output(model, rest));
    let rec = funnelrt::run::recording_from_plant(&log, &reference, &sc.funnel);
    let meta = funnelrt::record::RunMeta {
        scenario: sc.name.clone(),
        controller: "ff+fb".into(),
        rate_hz: sc.control.rate_hz,
    };
    let summary = rec.summary(&meta, 0);
    println!(
        "restarted plant: max_e {} m, min margin {}",
        summary.max_e, summary.min_margin
    );
    // The guarantee needs the loop to run: a plant late past the stale limit under machine
    // load gets the safe output (feedback off) for a while, which the funnel does not cover.
    if common::load_guard(
        "hil_faults: funnel of the restarted plant",
        "stale episodes besides the restart's",
        episodes.len() as u64 - 1,
        0,
    ) {
        assert!(
            summary.min_margin > 0.0,
            "the restarted plant left the funnel"
        );
    }
}

#[test]
fn killing_the_controller_makes_the_plant_apply_the_safe_input_within_its_timeout() {
    let _one = exclusive();
    let dir = common::out_dir("hil_kill_controller");
    let scenario = common::scenario("b-mismatch.toml");
    let scenario = scenario.to_str().unwrap();
    let prefix = common::unique_prefix("kill_controller");
    let plant_dir = dir.join("plant");
    let timeout_periods = 5;
    let mut plant = common::start(
        common::plant_bin(),
        &[
            scenario,
            "--services",
            &prefix,
            "--out",
            plant_dir.to_str().unwrap(),
            "--input-timeout-periods",
            "5",
            "--safe-input",
            "0",
        ],
    );
    let ctrl_args = |out: &std::path::Path| {
        vec![
            scenario.to_owned(),
            "--controller".into(),
            "ff+fb".into(),
            "--services".into(),
            prefix.clone(),
            "--out".into(),
            out.to_str().unwrap().to_owned(),
        ]
    };
    let a1 = ctrl_args(&dir.join("controller1"));
    let mut controller1 = common::start(
        common::controller_bin(),
        &a1.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    // The kill once the first controller answers the plant (not after a fixed sleep: its
    // table solve can outlast one on a loaded machine, and the plant would never meet it).
    common::wait_for_plant_time(&prefix, 0.7);
    common::signal(&controller1, libc::SIGKILL);
    let _ = controller1.wait();
    sleep_ms(300);
    let a2 = ctrl_args(&dir.join("controller2"));
    let mut controller2 = common::start(
        common::controller_bin(),
        &a2.iter().map(String::as_str).collect::<Vec<_>>(),
    );
    assert!(
        common::wait_bounded(&mut plant, Duration::from_secs(60)),
        "plant did not complete"
    );
    assert!(common::wait_bounded(
        &mut controller2,
        Duration::from_secs(60)
    ));

    let report = common::json(&plant_dir.join("plant.json"));
    assert_eq!(
        report["controller_sessions"], 2,
        "the restarted controller is a new session"
    );
    let log = plant_log(&plant_dir);
    let rows = log.rows();
    let first_safe = report["first_safe_after_contact"]
        .as_u64()
        .expect("went safe") as usize;
    // The last period that still received a new input before the controller died.
    let last_new = (1..first_safe)
        .rev()
        .find(|&k| rows[k].input_seq != rows[k - 1].input_seq)
        .expect("inputs arrived before the kill");
    println!(
        "controller killed: last new input at plant period {last_new}, safe input from period \
         {first_safe} ({} periods later; timeout {timeout_periods} periods)",
        first_safe - last_new
    );
    // Exactly the first read at which the last new input was older than the timeout (read
    // times from the plant's log, so a loaded machine cannot blur it).
    let timeout = Nanos(PERIOD_NS * timeout_periods as i64);
    let arrival = rows[last_new].input_read;
    for r in &rows[last_new + 1..first_safe] {
        assert!(r.input_read - arrival <= timeout, "held within the timeout");
        assert!(!r.status.contains(PlantStatus::SAFE_INPUT));
    }
    assert!(
        rows[first_safe].input_read - arrival > timeout,
        "safe input before the timeout"
    );

    // Safe means the configured safe input, until the new controller is heard.
    let resumed = (first_safe..rows.len())
        .find(|&k| !rows[k].status.contains(PlantStatus::SAFE_INPUT))
        .expect("the restarted controller took over");
    for r in &rows[first_safe..resumed] {
        assert!(r.status.contains(PlantStatus::SAFE_INPUT));
        assert_eq!(r.command.u, Vector::<2>::zeros());
        assert_eq!(r.input_seq, NO_SEQ);
    }
    let after = &rows[resumed..];
    let controlled = after.iter().filter(|r| r.input_seq != NO_SEQ).count();
    let answered = after
        .iter()
        .filter(|r| r.answered_state_seq == r.seq)
        .count();
    println!(
        "restarted controller heard from plant period {resumed}; after that {controlled} of {} \
         periods held its input ({answered} the answer to their own state)",
        after.len()
    );
    // Majorities, not timing quality: a loaded machine makes periods late, but a controller
    // that is not heard (or a plant that did not re-align: ~1 % answered) fails these.
    assert!(
        controlled * 2 > after.len(),
        "the restarted controller drives the plant"
    );
    assert!(
        answered * 2 > after.len(),
        "the plant re-aligned to the restarted controller's deadlines"
    );
}

#[test]
fn garbage_on_the_state_channel_is_rejected_counted_and_never_used() {
    let _one = exclusive();
    let dir = common::out_dir("hil_garbage");
    let path = common::scenario("b-mismatch.toml");
    let scenario = Scenario::load(&path).unwrap();
    let System::FiveBar { model, rest, .. } = &scenario.system else {
        panic!("five-bar")
    };
    let prefix = common::unique_prefix("garbage");
    let ctrl_dir = dir.join("controller");

    // This test is the plant: it publishes on the state channel itself.
    let node = services::create_node("garbage_plant").unwrap();
    let tx = Sender::<StateMsg>::open(&node, &prefix).unwrap();
    let mut controller = common::start(
        common::controller_bin(),
        &[
            path.to_str().unwrap(),
            "--controller",
            "ff+fb",
            "--services",
            &prefix,
            "--out",
            ctrl_dir.to_str().unwrap(),
            "--max-seconds",
            "30",
        ],
    );
    let mut y = Vector::<2>::zeros();
    funnelrt_shared::model::Model::output(model, rest, &mut y);
    let session = 42;
    let state = |seq: u64| {
        let meas = Measurement::<5, 2> {
            t: Nanos(seq as i64 * PERIOD_NS),
            q: *rest,
            v: Vector::zeros(),
            y,
        };
        let mut msg = StateMsg::from_measurement(&meas, &Vector::zeros());
        msg.session = session;
        msg.seq = seq;
        msg.stamp = realtime::now();
        msg
    };
    // Wait (bounded) until the controller's first input shows it is up.
    let input_rx =
        services::Latest::<funnelrt_shared::msg::ControlInput>::open(&node, &prefix).unwrap();
    let up_by = realtime::now() + Nanos(30_000_000_000);
    while input_rx.newest().unwrap().is_none() {
        assert!(realtime::now() < up_by, "controller did not start");
        sleep_ms(5);
    }
    let mut seq = 0;
    let send_valid = |n: u64, seq: &mut u64| {
        for _ in 0..n {
            tx.send(&state(*seq)).unwrap();
            *seq += 1;
            sleep_ms(2);
        }
    };
    send_valid(20, &mut seq);
    let garbage: Vec<(&str, StateMsg)> = vec![
        ("non_finite", {
            let mut m = state(seq);
            m.q[1] = f64::NAN;
            m
        }),
        ("schema_version", {
            let mut m = state(seq + 1);
            m.schema_version = 99;
            m
        }),
        ("dimension", {
            let mut m = state(seq + 2);
            m.n = 4;
            m
        }),
        ("out_of_range", {
            let mut m = state(seq + 3);
            m.v[0] = 1e9;
            m
        }),
        ("seq_backwards", {
            let mut m = state(3);
            m.q[0] = 7.0; // a marker no valid state carries
            m
        }),
    ];
    let garbage_seqs: Vec<u64> = (seq..seq + 4).collect();
    seq += 4;
    // Each bad message stays the newest state until the controller has rejected it (its
    // telemetry's reject counter moved): no window of fixed length that a stall could close.
    let telemetry =
        services::Latest::<funnelrt_shared::msg::ControllerTelemetry>::open(&node, &prefix)
            .unwrap();
    let mut rejected_so_far = (0, [0u32; funnelrt_shared::msg::REJECT_SLOTS]);
    let mut read_rejected = || {
        while let Some(t) = telemetry.newest().unwrap() {
            rejected_so_far = (t.rejected, t.rejected_by_reason);
        }
        rejected_so_far
    };
    for (kind, msg) in &garbage {
        let before = read_rejected();
        tx.send(msg).unwrap();
        let by = realtime::now() + Nanos(10_000_000_000);
        while read_rejected() == before {
            assert!(
                realtime::now() < by,
                "the controller did not reject the {kind} state within 10 s"
            );
            sleep_ms(1);
        }
        // The telemetry names the reason (the monitor shows it): exactly this kind moved.
        let after = read_rejected();
        for (i, reason) in funnelrt_shared::msg::Reject::ALL.iter().enumerate() {
            let moved = after.1[i] - before.1[i];
            let expected = u32::from(reason.name() == *kind);
            assert_eq!(
                moved,
                expected,
                "telemetry's {} count after the {kind} state",
                reason.name()
            );
        }
        send_valid(1, &mut seq);
    }
    // Finish the controller's horizon: a valid state at t_end.
    sleep_ms(5);
    let steps = (scenario.horizon[1] / scenario.control_period()).round() as u64;
    let mut last = state(steps);
    last.seq = seq + 1_000_000;
    tx.send(&last).unwrap();
    assert!(
        common::wait_bounded(&mut controller, Duration::from_secs(30)),
        "controller did not complete"
    );

    let report = common::json(&ctrl_dir.join("controller.json"));
    println!("rejected: {}", report["rejected"]);
    for (kind, _) in &garbage {
        assert_eq!(report["rejected"][kind], 1, "rejected as {kind}");
    }
    let (header, rows) = common::csv(&ctrl_dir.join("controller.csv"));
    let answered = common::column(&header, &rows, "state_seq");
    let mq1 = common::column(&header, &rows, "mq1");
    let mq2 = common::column(&header, &rows, "mq2");
    let mut previous = 0u64;
    for i in 0..rows.len() {
        if answered[i].is_empty() {
            continue;
        }
        let s: u64 = answered[i].parse().unwrap();
        assert!(
            s >= previous,
            "answered state {s} after {previous}: a backwards state was used"
        );
        assert!(!garbage_seqs.contains(&s), "answered the garbage state {s}");
        previous = s;
        let (q1, q2): (f64, f64) = (mq1[i].parse().unwrap(), mq2[i].parse().unwrap());
        assert!(
            q1.is_finite() && q2.is_finite() && q1 != 7.0,
            "garbage reached the law"
        );
    }
    for name in ["u1", "u2"] {
        for u in common::column(&header, &rows, name) {
            assert!(
                u.parse::<f64>().unwrap().is_finite(),
                "non-finite input {u}"
            );
        }
    }
}

#[test]
fn sigint_ends_both_processes_cleanly_with_the_recording_written() {
    let _one = exclusive();
    let dir = common::out_dir("hil_sigint");
    let scenario = common::scenario("b-mismatch.toml");
    let prefix = common::unique_prefix("sigint");
    let out = dir.join("out");
    let mut run = common::start(
        common::funnelrt_bin(),
        &[
            "run",
            scenario.to_str().unwrap(),
            "--controller",
            "ff+fb",
            "--services",
            &prefix,
            "--out",
            out.to_str().unwrap(),
        ],
    );
    // SIGINT once the loop runs (its telemetry answers plant time 0.5 s), not after a fixed
    // sleep: under load the setup alone took longer than 1.5 s and the run had 0 samples.
    let node = services::create_node("sigint_watch").unwrap();
    let until = realtime::now() + Nanos::from_secs_f64(120.0);
    let telemetry = loop {
        if let Ok(rx) = services::Latest::<funnelrt_shared::msg::ControllerTelemetry>::open_existing(
            &node, &prefix,
        ) {
            break rx;
        }
        assert!(
            realtime::now() < until,
            "the run's telemetry never appeared"
        );
        sleep_ms(20);
    };
    while !matches!(telemetry.newest(), Ok(Some(m)) if m.t.as_secs_f64() >= 0.5) {
        assert!(realtime::now() < until, "the run never reached t = 0.5 s");
        sleep_ms(1);
    }
    common::signal(&run, libc::SIGINT);
    let ok = common::wait_bounded(&mut run, Duration::from_secs(30));
    assert!(!ok, "an interrupted run reports that it did not complete");

    let controller = common::json(&out.join("controller.json"));
    let plant = common::json(&out.join("plant.json"));
    let summary = common::json(&out.join("summary.json"));
    println!(
        "after SIGINT: controller '{}' after {} cycles, plant '{}' after {} steps, {} samples \
         recorded",
        controller["end_reason"],
        controller["cycles"],
        plant["end_reason"],
        plant["steps"],
        summary["samples"]
    );
    assert_eq!(controller["end_reason"], "termination signal");
    assert_eq!(plant["end_reason"], "termination signal");
    assert_eq!(summary["completed"], false);
    let samples = summary["samples"].as_u64().unwrap();
    assert!(
        samples > 0 && samples < 3001,
        "a partial recording: {samples} samples"
    );
    let (_, rows) = common::csv(&out.join("run.csv"));
    assert_eq!(
        rows.len() as u64,
        samples,
        "run.csv holds every recorded sample"
    );
    assert!(out.join("plot.svg").exists() && out.join("timing.json").exists());
}

/// What one `funnelrt run` of B-mismatch (3 s, ff+fb, `--no-rt`) on `prefix` left: exit code,
/// summary, controller.json, plant.json.
struct RunReports {
    code: Option<i32>,
    summary: serde_json::Value,
    controller: serde_json::Value,
    plant: serde_json::Value,
}

fn launcher_run(test: &str, prefix: &str) -> RunReports {
    let out = common::out_dir(test).join("out");
    let mut run = common::start_launcher(
        common::funnelrt_bin(),
        &common::scenario("b-mismatch.toml"),
        &out,
        prefix,
        &["--controller", "ff+fb", "--no-rt", "--wait", "sleep"],
    );
    let code = common::wait_bounded_code(&mut run, Duration::from_secs(180));
    RunReports {
        code,
        summary: common::json(&out.join("summary.json")),
        controller: common::json(&out.join("controller.json")),
        plant: common::json(&out.join("plant.json")),
    }
}

/// Runs B-mismatch on `run_prefix` while this thread publishes a NaN state and a NaN input
/// on `flood_prefix` every half period (opened before the run starts, bounded at 200 s);
/// returns the run's reports and the number of samples sent. The ports are not `Send`, so the
/// run goes to a thread and the flood stays here.
fn run_flooded(test: &'static str, run_prefix: &str, flood_prefix: &str) -> (RunReports, u64) {
    let node = services::create_node("flooder").unwrap();
    let states = Sender::<StateMsg>::open(&node, flood_prefix).unwrap();
    let inputs = Sender::<ControlInput>::open(&node, flood_prefix).unwrap();
    let prefix = run_prefix.to_string();
    let run = std::thread::spawn(move || launcher_run(test, &prefix));
    let mut state =
        StateMsg::from_measurement(&Measurement::<5, 2>::default(), &Vector::<2>::zeros());
    state.q[0] = f64::NAN;
    state.session = 7;
    let mut input = ControlInput::from_command(&Command::<2> {
        u: Vector::repeat(f64::NAN),
        ..Command::default()
    });
    input.session = 7;
    let until = realtime::now() + Nanos::from_secs_f64(200.0);
    let mut sent = 0u64;
    while !run.is_finished() && realtime::now() < until {
        state.seq = sent;
        input.seq = sent;
        state.stamp = realtime::now();
        states.send(&state).unwrap();
        inputs.send(&input).unwrap();
        sent += 1;
        std::thread::sleep(Duration::from_micros(500));
    }
    (run.join().unwrap(), sent)
}

/// A process that opens `P/plant_state` and `P/control_input` before the plant starts and
/// publishes a NaN state and a NaN input every half period until the run ends (bounded, 200 s):
/// the controller's one receive per cycle used to return the flooder's sample (issue 27, law
/// in 2891 of 11316 cycles, loop lost). Now each side drains its channel, so the law runs in
/// every cycle the plant's state is fresh: the stale share of the cycles is that of a run
/// measured side by side in this test under the same flooder publishing on an unrelated
/// prefix (the same wake-ups and sends on the two cores, so the comparison isolates the
/// channel; CI measured +1.3 % against a baseline without any flooder). Within 1 % of the
/// cycles on a quiet machine, 5 % under load; both floods are counted as `non_finite` rejects
/// (and the decoy's by neither side); the funnel holds on a loop undisturbed by the load.
#[test]
fn a_second_publisher_flooding_nan_before_and_after_the_plant_starts_starves_neither_side() {
    let _one = exclusive();
    let (baseline, _) = run_flooded(
        "hil_flood_baseline",
        &common::unique_prefix("flood_base"),
        &common::unique_prefix("flood_decoy"),
    );
    let prefix = common::unique_prefix("flood");
    let (flooded, sent) = run_flooded("hil_flood", &prefix, &prefix);
    let share = |r: &RunReports| {
        let stale = r.controller["stale_cycles"].as_f64().unwrap();
        stale / r.controller["cycles"].as_f64().unwrap()
    };
    let rejected = |r: &serde_json::Value| r["rejected"]["non_finite"].as_u64().unwrap();
    println!(
        "flooder: {sent} NaN states and inputs sent; stale share {:.4} (flooder on another prefix \
         {:.4}); law cycles {} of {} (without {} of {}); rejected non-finite: controller {}, \
         plant {}; min margin {} (without {}); exit {:?} (without {:?})",
        share(&flooded),
        share(&baseline),
        flooded.controller["law_cycles"],
        flooded.controller["cycles"],
        baseline.controller["law_cycles"],
        baseline.controller["cycles"],
        rejected(&flooded.controller),
        rejected(&flooded.plant),
        flooded.summary["min_margin"],
        baseline.summary["min_margin"],
        flooded.code,
        baseline.code,
    );
    assert_eq!(
        flooded.summary["completed"], true,
        "the flooded run completed"
    );
    // The floods were read (so the drain, not luck, kept them out) and counted by reason: a
    // new flood sample waits at nearly every read (two per period are sent), so at least a
    // quarter of the reads the run made (a loaded machine runs fewer: 1220 cycles of 3000
    // once, with 979 rejects), where a receiver that never reads them counts none.
    let count = |r: &serde_json::Value, key: &str| r[key].as_u64().unwrap();
    assert!(
        rejected(&flooded.controller) > count(&flooded.controller, "cycles") / 4,
        "the state flood was not read: {} rejects in {} cycles",
        rejected(&flooded.controller),
        count(&flooded.controller, "cycles")
    );
    assert!(
        rejected(&flooded.plant) > count(&flooded.plant, "steps") / 4,
        "the input flood was not read: {} rejects in {} steps",
        rejected(&flooded.plant),
        count(&flooded.plant, "steps")
    );
    assert_eq!(
        rejected(&baseline.controller),
        0,
        "the decoy's flood reached the controller"
    );
    assert_eq!(
        rejected(&baseline.plant),
        0,
        "the decoy's flood reached the plant"
    );
    // Starved, the controller was stale in 3 of 4 cycles; the machine's load alone makes
    // 4-6 % of the cycles stale under `--no-rt` on the shared machine, differing by up to 2 %
    // between two runs. So: at most 5 % more always, and the goal's 1 % on a quiet machine.
    let more = share(&flooded) - share(&baseline);
    assert!(
        more <= 0.05,
        "the flooder made the controller stale: {:.4} of the cycles against {:.4} without",
        share(&flooded),
        share(&baseline)
    );
    // The 1 % needs two undisturbed loops: few stale cycles in the baseline, and few missed
    // deadlines in both (CI measured 2169 cycles of 3000 in one run and 2799 in the other: the
    // controller itself was not scheduled). A starved controller misses no deadline, so the
    // second guard does not hide starvation.
    let count = |r: &RunReports, key: &str| count(&r.controller, key);
    let quiet = common::load_guard(
        "hil_faults: stale share with the flooder within 1 % of the cycles of that without",
        "stale cycles without the flooder",
        count(&baseline, "stale_cycles"),
        count(&baseline, "cycles") / 100,
    ) && common::load_guard(
        "hil_faults: stale share with the flooder within 1 % of the cycles of that without",
        "missed deadlines in the two runs",
        count(&baseline, "deadline_misses") + count(&flooded, "deadline_misses"),
        (count(&baseline, "cycles") + count(&flooded, "cycles")) / 20,
    );
    if quiet {
        assert!(more <= 0.01, "stale share {more:+.4} with the flooder");
    }
    let safe = |r: &RunReports| r.plant["safe_steps"].as_f64().unwrap();
    let steps = flooded.plant["steps"].as_f64().unwrap();
    assert!(
        safe(&flooded) <= safe(&baseline) + 0.05 * steps,
        "the flooder made the plant apply the safe input: {} steps against {} without",
        safe(&flooded),
        safe(&baseline)
    );
    // The funnel needs a loop undisturbed by the load (as in tests/hil_outage.rs).
    let stale = flooded.controller["stale_cycles"].as_u64().unwrap();
    if common::load_guard(
        "hil_faults: the funnel held under the flood",
        "stale cycles",
        stale,
        20,
    ) {
        assert_eq!(flooded.code, Some(0), "the flooded run held the funnel");
    }
}
