//! `funnelrt monitor` attached to a running `funnelrt run`: it records (nearly) every telemetry
//! sample of the span it was attached, the values are the controller's own (compared with
//! controller.csv), and its plain lines parse; it refuses a prefix where nothing runs.

mod common;

use std::collections::HashMap;
use std::process::{Command, Output};
use std::time::{Duration, Instant};

/// Starts the monitor on `prefix` until it attaches (the run's services appear only after its
/// setup) and returns its output when it ends with the run.
fn monitor_until_the_run_ends(prefix: &str, csv: &std::path::Path) -> Output {
    let start = Instant::now();
    loop {
        let out = Command::new(common::funnelrt_bin())
            .args(["monitor", "--services", prefix, "--plain", "--csv"])
            .arg(csv)
            .output()
            .expect("the monitor runs");
        let err = common::text(&out.stderr);
        if out.status.success() || !err.contains("cannot attach") {
            return out;
        }
        assert!(
            start.elapsed() < Duration::from_secs(120),
            "the monitor never attached: {err}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}

#[test]
fn the_monitor_records_the_telemetry_of_the_span_it_was_attached() {
    let dir = common::out_dir("monitor_attached");
    let scenario = common::with_horizon("b-mismatch.toml", 3.0, &dir);
    let out = dir.join("run");
    let prefix = common::unique_prefix("monitor");
    let mut run = common::start_launcher(common::funnelrt_bin(), &scenario, &out, &prefix, &[]);
    let csv = dir.join("telemetry.csv");
    let monitor = monitor_until_the_run_ends(&prefix, &csv);
    assert!(
        common::wait_bounded(&mut run, Duration::from_secs(120)),
        "the run failed"
    );
    assert!(
        monitor.status.success(),
        "monitor: {}",
        common::text(&monitor.stderr)
    );

    // Every plain line is `key=value` fields, and the cycle count grows.
    let plain = common::text(&monitor.stdout);
    let mut cycles = Vec::new();
    for line in plain.lines() {
        let fields: HashMap<&str, &str> = line
            .split(' ')
            .map(|f| {
                f.split_once('=')
                    .unwrap_or_else(|| panic!("not key=value: {f} in {line}"))
            })
            .collect();
        if let Some(c) = fields.get("cycle") {
            cycles.push(c.parse::<u64>().expect("cycle is a number"));
        }
    }
    assert!(cycles.len() >= 5, "too few plain lines:\n{plain}");
    assert!(cycles.windows(2).all(|w| w[0] <= w[1]), "{cycles:?}");

    // The CSV: every field parses; the rows cover ≥ 95 % of the cycles of the attached span.
    let (header, rows) = common::csv(&csv);
    assert_eq!(header[1], "seq");
    for row in &rows {
        assert_eq!(row.len(), header.len(), "{row:?}");
        for (name, field) in header.iter().zip(row) {
            let ok = field.parse::<f64>().is_ok() || (name == "state_seq" && field.is_empty());
            assert!(ok, "column {name}: `{field}`");
        }
    }
    let seqs: Vec<u64> = common::column(&header, &rows, "seq")
        .iter()
        .map(|s| s.parse().unwrap())
        .collect();
    let (first, last) = (seqs[0], *seqs.last().unwrap());
    let span = last - first + 1;
    let share = rows.len() as f64 / span as f64;
    common::say(&format!(
        "monitor: {} of {span} telemetry samples of the attached span ({:.2} %)",
        rows.len(),
        100.0 * share
    ));
    assert!(span > 500, "attached for only {span} cycles");
    assert!(share >= 0.95, "{} of {span} samples", rows.len());

    // The values are the controller's: e_norm per cycle equals controller.csv's.
    let (ch, crows) = common::csv(&out.join("controller.csv"));
    let by_cycle: HashMap<&str, &str> = common::column(&ch, &crows, "cycle")
        .into_iter()
        .zip(common::column(&ch, &crows, "e_norm"))
        .collect();
    let e_norm = common::column(&header, &rows, "e_norm");
    for (seq, e) in common::column(&header, &rows, "seq").iter().zip(e_norm) {
        let logged: f64 = by_cycle[seq].parse().unwrap();
        let seen: f64 = e.parse().unwrap();
        assert!(
            logged == seen || (logged.is_nan() && seen.is_nan()),
            "cycle {seq}: monitor {seen}, controller.csv {logged}"
        );
    }
}

#[test]
fn the_monitor_refuses_a_prefix_where_nothing_runs() {
    let prefix = common::unique_prefix("monitor_nothing");
    let out = common::funnelrt(&["monitor", "--services", &prefix, "--plain"]);
    assert_eq!(out.status.code(), Some(1));
    let err = common::text(&out.stderr);
    assert!(
        err.contains("cannot attach") && err.contains(&prefix),
        "{err}"
    );
}
