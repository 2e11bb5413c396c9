//! `funnelrt monitor` attached to a running `funnelrt run`: it records (nearly) every telemetry
//! sample of the span it was attached, the values are the controller's own (compared with
//! controller.csv), and its plain lines parse; it refuses a prefix where nothing runs.

mod common;

use std::collections::HashMap;
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

/// Starts `funnelrt monitor --services PREFIX --plain --once ARGS..` (stdout and stderr
/// captured), before the run it watches exists.
fn start_monitor_first(prefix: &str, args: &[&str]) -> std::process::Child {
    Command::new(common::funnelrt_bin())
        .args(["monitor", "--services", prefix, "--plain", "--once"])
        .args(args)
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("the monitor starts")
}

/// The monitor's output once it exited by itself within `limit` (killed and failed otherwise).
fn monitor_output(mut monitor: std::process::Child, limit: Duration) -> Output {
    let start = Instant::now();
    while monitor.try_wait().expect("wait for the monitor").is_none() {
        if start.elapsed() > limit {
            let _ = monitor.kill();
            let out = monitor.wait_with_output().unwrap();
            panic!(
                "the monitor did not exit within {limit:?} of the run's end:\n{}\n{}",
                common::text(&out.stdout),
                common::text(&out.stderr)
            );
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    monitor.wait_with_output().unwrap()
}

#[test]
fn the_monitor_records_the_telemetry_of_the_span_it_was_attached() {
    let dir = common::out_dir("monitor_attached");
    let scenario = common::with_horizon("b-mismatch.toml", 3.0, &dir);
    let out = dir.join("run");
    let prefix = common::unique_prefix("monitor");
    let csv = dir.join("telemetry.csv");
    // The monitor first: it waits for the run, then follows it to its end.
    let monitor = start_monitor_first(&prefix, &["--csv", csv.to_str().unwrap()]);
    // Beside the monitor, a thread of this process that sleeps as the monitor's reader does:
    // held off for more than 100 ms (the telemetry buffer lasts 256 ms), it says the machine was
    // loaded enough for the reader to lose samples through no fault of its own.
    let probe = common::HoldOffProbe::start(Duration::from_millis(100));
    std::thread::sleep(Duration::from_millis(300));
    let mut run = common::start_launcher(common::funnelrt_bin(), &scenario, &out, &prefix, &[]);
    // A second monitor attaches late, once the first has seen a second of the run.
    let late = {
        let start = Instant::now();
        while !std::fs::read_to_string(&csv).is_ok_and(|t| t.lines().count() > 1000) {
            assert!(
                start.elapsed() < Duration::from_secs(120),
                "no telemetry recorded"
            );
            std::thread::sleep(Duration::from_millis(20));
        }
        start_monitor_first(&prefix, &[])
    };
    assert!(
        common::wait_bounded(&mut run, Duration::from_secs(120)),
        "the run failed"
    );
    let (held_off, longest) = probe.finish();
    let monitor = monitor_output(monitor, Duration::from_secs(60));
    let late = monitor_output(late, Duration::from_secs(60));
    // Attached a second into the run, its minimum covers only what it saw, and says so.
    let late_plain = common::text(&late.stdout);
    let late_last = late_plain.lines().rev().nth(1).expect("a plain line");
    assert!(
        late_last.contains("min_margin_over=since_attach"),
        "{late_last}"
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
    // Started before a 3 s run, it printed a line per 100 ms while the run ran.
    assert!(cycles.len() >= 20, "too few plain lines:\n{plain}");
    assert!(cycles.windows(2).all(|w| w[0] <= w[1]), "{cycles:?}");
    // It said once that it waited, and printed no NaN (unused gain slots are left out).
    let err = common::text(&monitor.stderr);
    assert_eq!(
        err.matches("waiting for a funnelrt run").count(),
        1,
        "{err}"
    );
    assert!(!plain.contains("NaN"), "{plain}");
    // iceoryx2's "No config file was loaded" warning is silenced (issue 28).
    assert!(!err.contains("No config file"), "{err}");
    // Its last line gives the run's own figures, those of summary.json.
    let end = plain.lines().last().unwrap();
    let summary = common::json(&out.join("summary.json"));
    let expected = format!(
        "run_min_margin={:.4} ",
        summary["min_margin"].as_f64().unwrap()
    );
    assert!(
        end.starts_with("ended=run ") && end.contains(&expected),
        "{end}\n{summary}"
    );

    // The CSV: every field parses; the rows cover ≥ 95 % of the telemetry the controller
    // published over the attached span (its controller.csv rows: a controller held off by load
    // skips deadlines and publishes nothing for them, which is no sample the monitor lost).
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
    let (ch, crows) = common::csv(&out.join("controller.csv"));
    let span = common::column(&ch, &crows, "cycle")
        .iter()
        .map(|c| c.parse::<u64>().unwrap())
        .filter(|c| (first..=last).contains(c))
        .count();
    let share = rows.len() as f64 / span as f64;
    common::say(&format!(
        "monitor: {} of {span} telemetry samples published over the attached span ({:.2} %), \
         seqs {first}..={last}; the probe beside it held off {held_off} times > 100 ms \
         (longest {longest:?})",
        rows.len(),
        100.0 * share
    ));
    assert!(span > 500, "attached for only {span} published samples");
    assert!(rows.len() <= span, "more rows than samples published");
    if common::load_guard(
        "monitor: 95 % of the samples",
        "probe hold-offs",
        held_off,
        0,
    ) {
        assert!(share >= 0.95, "{} of {span} samples", rows.len());
    }

    // The values are the controller's: e_norm per cycle equals controller.csv's.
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
fn the_monitor_gives_up_after_wait_for_when_nothing_runs_on_its_prefix() {
    let prefix = common::unique_prefix("monitor_nothing");
    let out = common::funnelrt(&[
        "monitor",
        "--services",
        &prefix,
        "--plain",
        "--wait-for",
        "0.5",
    ]);
    assert_eq!(out.status.code(), Some(1));
    let err = common::text(&out.stderr);
    assert!(
        err.contains("no running funnelrt run found") && err.contains(&prefix),
        "{err}"
    );
}
