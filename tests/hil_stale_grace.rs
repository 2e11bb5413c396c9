//! The stale grace period with the real binaries over iceoryx2: the plant withholds ten states
//! (`--stall-at`, `--stall-periods`), the controller (`--stale-grace-periods 3`) commands the
//! feedforward at the predicted time open loop for the grace period, exactly the table's
//! u_ff(t + T/2) with the feedback off, then the safe input until states come back, and the run
//! completes.

mod common;

use std::time::Duration;

use funnelrt_controller::run_table::{FeedforwardOptions, table_for_run};
use funnelrt_shared::model::Vector;
use funnelrt_shared::scenario::Scenario;
use funnelrt_shared::signals::ControlStatus;

const PERIOD_NS: i64 = 1_000_000;
const GRACE: i64 = 3;
const STALE: i64 = 3;

#[test]
fn a_stalled_plant_gets_the_feedforward_for_the_grace_period_then_the_safe_input() {
    let dir = common::out_dir("hil_stale_grace");
    let scenario_path = common::scenario("b-mismatch.toml");
    let scenario = Scenario::load(&scenario_path).unwrap();
    let options = FeedforwardOptions::default();
    let table = table_for_run(&scenario, &options).expect("feedforward table");
    let table_path = dir.join("feedforward.fft");
    table.write(&table_path).unwrap();
    let prefix = common::unique_prefix("stale_grace");
    let (sc, tp, out) = (
        scenario_path.to_str().unwrap(),
        table_path.to_str().unwrap(),
        dir.to_str().unwrap(),
    );
    // Scenario, services, output directory and table: the same for both processes.
    let both = [sc, "--services", &prefix, "--out", out, "--table", tp];
    let (stale, grace) = (STALE.to_string(), GRACE.to_string());
    let plant_args = [&both[..], &["--stall-at", "1.1", "--stall-periods", "10"]].concat();
    let ctrl_args = [
        &both[..],
        &[
            "--controller",
            "ff+fb",
            "--stale-periods",
            &stale,
            "--stale-grace-periods",
            &grace,
            "--max-seconds",
            "30",
        ],
    ]
    .concat();
    let mut plant = common::start(common::plant_bin(), &plant_args);
    let mut controller = common::start(common::controller_bin(), &ctrl_args);
    assert!(
        common::wait_bounded(&mut controller, Duration::from_secs(120)),
        "the controller did not complete"
    );
    assert!(
        common::wait_bounded(&mut plant, Duration::from_secs(120)),
        "the plant did not complete"
    );
    let report = common::json(&dir.join("controller.json"));
    assert_eq!(report["completed"], true, "the run completes");
    assert_eq!(common::json(&dir.join("plant.json"))["completed"], true);

    let (header, rows) = common::csv(&dir.join("controller.csv"));
    let col = |name: &str| common::column(&header, &rows, name);
    let (deadline, state_seq, state_t, stamp, status) = (
        col("deadline_ns"),
        col("state_seq"),
        col("state_t_ns"),
        col("state_stamp_ns"),
        col("status"),
    );
    let (u1, u2, ufb1, ufb2) = (col("u1"), col("u2"), col("ufb1"), col("ufb2"));
    let num = |s: &str| s.parse::<f64>().unwrap();
    // The last state before the stall: seq 1099 (t = 1.099 s). The withheld states 1100..=1109
    // are never answered; the first one answered after the stall is 1110, or a later one when the
    // controller's cycle after the stall came late and read the newest state (a loaded machine).
    // (Rows of cycles that had no state yet leave the column empty.)
    let seq = |i: usize| state_seq[i].parse::<u64>().ok();
    let last = (0..rows.len())
        .find(|&i| seq(i) == Some(1099))
        .expect("state 1099 answered");
    let back = (last + 1..rows.len())
        .find(|&i| seq(i) > Some(1099))
        .expect("a state answered after the stall");
    assert!(
        seq(back) >= Some(1110),
        "state {:?} answered, but the plant withheld 1100..=1109",
        seq(back)
    );
    let (t_last, stamp_last) = (num(state_t[last]) as i64, num(stamp[last]) as i64);
    let (mut open_loop, mut safe) = (0, 0);
    let mut u_ff = Vector::<2>::zeros();
    for i in last + 1..back {
        let s = ControlStatus(status[i].parse().unwrap());
        let age = num(deadline[i]) as i64 - stamp_last;
        if s.contains(ControlStatus::OPEN_LOOP) {
            assert!(s.contains(ControlStatus::STALE_MEASUREMENT));
            // Stale (older than 3 periods) and within the grace (at most 3 + 3 periods).
            assert!(age > STALE * PERIOD_NS && age <= (STALE + GRACE + 1) * PERIOD_NS);
            let periods = (age as f64 / PERIOD_NS as f64).round() as i64;
            let t = (t_last + periods * PERIOD_NS) as f64 * 1e-9 + 0.5e-3;
            table.u_ff_at(t, options.interpolation, &mut u_ff);
            assert_eq!(
                (num(u1[i]), num(u2[i])),
                (u_ff[0], u_ff[1]),
                "row {i}: u = the table's u_ff at t = {t} s"
            );
            assert_eq!((num(ufb1[i]), num(ufb2[i])), (0.0, 0.0), "feedback off");
            assert_eq!(safe, 0, "row {i}: open loop after the safe input");
            open_loop += 1;
        } else if s.contains(ControlStatus::STALE_MEASUREMENT) {
            assert!(
                age > (STALE + GRACE) * PERIOD_NS,
                "row {i}: safe within the grace"
            );
            assert_eq!(
                (num(u1[i]), num(u2[i])),
                (0.0, 0.0),
                "row {i}: the safe input"
            );
            safe += 1;
        }
    }
    // Deadlines the controller skipped between the last state before the stall and the first
    // after (it woke more than a period late, so it has no row for them): machine load. The
    // withheld states cannot cause a skip (the controller never waits for a state).
    let skipped: i64 = (last..back)
        .map(|i| (num(deadline[i + 1]) as i64 - num(deadline[i]) as i64) / PERIOD_NS - 1)
        .sum();
    // The stall as the controller saw it: the publish stamps of the last state before and the
    // first state after. A plant running late (machine load) publishes the states after the
    // stall in a catch-up burst, so the 10 withheld periods can shrink on the wall clock (CI saw
    // the state back 4 periods after 1099, with 57 late inputs in the plant): the safe-input
    // phase then never starts, and that is correct behaviour, not a fault of the controller.
    let seen_gap = (num(stamp[back]) as i64 - stamp_last) as f64 / PERIOD_NS as f64;
    // On time, state 1110 is published 11 periods after 1099; the safe input starts at an age of
    // more than STALE + GRACE = 6 periods, so a gap of 9 periods still leaves a cycle for it.
    let shrunk = (11.0 - seen_gap).max(0.0).ceil() as u64;
    println!(
        "stall of 10 periods, state gap seen as {seen_gap:.1} periods: {open_loop} open-loop cycles, then {safe} \
         on the safe input ({skipped} deadlines skipped meanwhile)"
    );
    assert!(open_loop <= GRACE + 1, "{open_loop} open-loop cycles");
    // Each phase lasts three periods or more: a controller that met every deadline of a stall
    // the plant kept on time has run in both.
    let controller_on_time = common::load_guard(
        "hil_stale_grace: a cycle in each phase",
        "deadlines skipped during the stall",
        skipped as u64,
        0,
    );
    let plant_on_time = common::load_guard(
        "hil_stale_grace: a cycle in each phase",
        "periods of the stall lost to the plant's lateness",
        shrunk,
        2,
    );
    if controller_on_time && plant_on_time {
        assert!(open_loop >= 1, "no open-loop cycle in the grace period");
        assert!(safe >= 1, "the safe input after the grace period");
    }
    assert!(report["open_loop_cycles"].as_u64().unwrap() >= open_loop as u64);
}
