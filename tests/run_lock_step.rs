//! `funnelrt run --lock-step`: the two processes over iceoryx2, with the plant publishing each
//! state only once the controller answered the last, equal `funnelrt simulate` of the same
//! scenario and controller bit for bit over the whole run: the law, the plant and the wire
//! between them add nothing but timing, and lock-step takes the timing out. No timing enters
//! the comparison, so it holds on a loaded machine too (no load guard); a difference is
//! reported with its sample, time and column.

mod common;

use std::time::Duration;

#[test]
fn a_lock_step_run_of_b_mismatch_equals_simulate_bit_for_bit_over_the_whole_run() {
    let scenario = common::scenario("b-mismatch.toml");
    let dir = common::out_dir("run_lock_step");
    let (rt, sim) = (dir.join("rt"), dir.join("sim"));
    assert!(
        common::run_launcher(
            &scenario,
            &rt,
            "lock_step",
            // Never stale: a controller held off by load must not switch to its stale
            // behaviour, which depends on the wall clock.
            &[
                "--controller",
                "ff+fb",
                "--lock-step",
                "--stale-periods",
                "100000"
            ]
        ),
        "funnelrt run --lock-step failed (see {})",
        rt.display()
    );
    let mut simulate = common::start(
        common::funnelrt_bin(),
        &[
            "simulate",
            scenario.to_str().unwrap(),
            "--controller",
            "ff+fb",
            "--out",
            sim.to_str().unwrap(),
        ],
    );
    assert!(common::wait_bounded(
        &mut simulate,
        Duration::from_secs(180)
    ));
    let summary = common::json(&rt.join("summary.json"));
    assert_eq!(summary["completed"], true, "{summary}");

    let (h_rt, rows_rt) = common::csv(&rt.join("run.csv"));
    let (h_sim, rows_sim) = common::csv(&sim.join("run.csv"));
    // Every column: time, the true state, the inputs held (ff and fb parts), the outputs, the
    // reference, the error and the funnel.
    assert_eq!(h_rt, h_sim, "the same columns");
    let columns = &h_sim;
    assert_eq!(rows_rt.len(), rows_sim.len(), "same sample grid");
    let t = common::column(&h_sim, &rows_sim, "t");
    let mut first: Option<(usize, &str, String, String)> = None;
    for name in columns {
        let a = common::column(&h_rt, &rows_rt, name);
        let b = common::column(&h_sim, &rows_sim, name);
        if let Some(k) = (0..a.len()).find(|&k| a[k] != b[k])
            && first.as_ref().is_none_or(|f| k < f.0)
        {
            first = Some((k, name.as_str(), a[k].to_owned(), b[k].to_owned()));
        }
    }
    println!(
        "lock-step run vs simulate: {} samples x {} columns compared; first difference {:?}",
        rows_sim.len(),
        columns.len(),
        first.as_ref().map(|f| (f.0, t[f.0], f.1))
    );
    if let Some((k, name, a, b)) = first {
        panic!(
            "the lock-step run diverges from simulate at sample {k} (t = {} s), column {name}: \
             run {a}, simulate {b}",
            t[k]
        );
    }
    let sim_summary = common::json(&sim.join("summary.json"));
    assert_eq!(summary["max_e"], sim_summary["max_e"]);
    assert_eq!(summary["min_margin"], sim_summary["min_margin"]);
}
