//! The latency bench's own arithmetic, which decides what `BENCHMARKS.md` says: cyclictest's
//! histogram read into ours, the segments of an interleaved row merged, and the goals of
//! issue 6 judged from the rows. The bench modules are compiled into this test as they are.

#[allow(dead_code)]
#[path = "../benches/latency/cyclictest.rs"]
mod cyclictest;
#[allow(dead_code)]
#[path = "../benches/latency/report.rs"]
mod report;
#[allow(dead_code)]
#[path = "../benches/latency/stats.rs"]
mod stats;

use report::{Goal, Verdict};
use stats::{Policy, Row};

/// Output of `cyclictest -m -p 80 -i 1000 -a 1 -t 1 -D 1 -q -h 12` on the development machine
/// (its bucket counts edited to known values; the overflow cycle list shortened).
const CYCLICTEST_OUTPUT: &str = "\
# /dev/cpu_dma_latency set to 0us
# Histogram
000000 000000
000007 000000
000008 000003
000009 000000
000011 000002
# Total: 000000005
# Min Latencies: 00008
# Avg Latencies: 00022
# Max Latencies: 00101
# Histogram Overflows: 00004
# Histogram Overflow at cycle number:
# Thread 0: 00000 00001 00002 00003
";

#[test]
fn cyclictest_buckets_are_read_in_ns_and_overflows_count_at_the_maximum() {
    let (h, overflows) = cyclictest::parse(CYCLICTEST_OUTPUT).expect("parses");
    assert_eq!(overflows, 4);
    assert_eq!(h.len(), 3 + 2 + 4, "bucket samples plus overflows");
    assert_eq!(h.count_at(8_000), 3);
    assert_eq!(h.count_at(11_000), 2);
    assert_eq!(
        h.count_at(101_000),
        4,
        "overflowed samples at cyclictest's max"
    );
    assert_eq!(h.min(), 8_000);
}

#[test]
fn cyclictest_output_without_its_summary_or_samples_is_refused() {
    let no_max = CYCLICTEST_OUTPUT.replace("# Max Latencies: 00101\n", "");
    assert!(
        cyclictest::parse(&no_max)
            .unwrap_err()
            .contains("Max Latencies")
    );
    let empty =
        "# Histogram\n000001 000000\n# Max Latencies: 00000\n# Histogram Overflows: 00000\n";
    assert!(cyclictest::parse(empty).unwrap_err().contains("empty"));
}

/// A row whose histogram holds `samples` (ns).
fn row(name: &str, samples: &[u64]) -> Row {
    let mut h = stats::histogram();
    for &s in samples {
        stats::record(&mut h, s as i64);
    }
    Row::new(name, h, Policy("SCHED_OTHER".into()))
}

#[test]
fn merged_segments_hold_every_sample_of_the_row_and_its_parts_and_a_failed_segment_fails_it() {
    let mut merged = Ok(row("rtt_x", &[100, 200]).with_part("leg", row("", &[50]).hist));
    stats::merge(
        &mut merged,
        Ok(row("rtt_x", &[300]).with_part("leg", row("", &[60, 70]).hist)),
    );
    let r = merged.as_ref().expect("merged");
    assert_eq!(r.hist.len(), 3);
    assert_eq!(r.parts[0].1.len(), 3);
    assert_eq!(r.hist.max(), 300);
    stats::merge(&mut merged, Err("peer died".into()));
    stats::merge(&mut merged, Ok(row("rtt_x", &[400])));
    assert_eq!(merged.err().as_deref(), Some("peer died"));
}

fn goal<'a>(goals: &'a [Goal], what: &str) -> &'a Goal {
    goals
        .iter()
        .find(|g| g.what.starts_with(what))
        .unwrap_or_else(|| panic!("no goal `{what}`"))
}

#[test]
fn round_trip_goals_are_the_ratios_of_the_rows_medians() {
    let rows = |spin: u64| {
        vec![
            row("rtt_funnelrt_spin", &[spin; 5]),
            row("rtt_iceoryx2_spin", &[1000; 5]),
            row("rtt_uds_spin", &[1800; 5]),
            row("rtt_atomic", &[300; 5]),
        ]
    };
    let goals = report::goals(&rows(1200), false);
    let p50 = goal(&goals, "rtt spin p50 ≤ 1.25x");
    assert_eq!(p50.verdict, Verdict::Met);
    assert!(p50.measured.starts_with("1.20x"), "{}", p50.measured);
    assert_eq!(
        goal(&goals, "rtt spin p50 ≥ 1.5x below UDS busy").verdict,
        Verdict::Met,
        "1800 / 1200 = 1.5: on the edge, met"
    );
    assert_eq!(
        goal(&goals, "rtt spin p50 / atomic").verdict,
        Verdict::Reported
    );
    let goals = report::goals(&rows(1300), false);
    assert_eq!(
        goal(&goals, "rtt spin p50 ≤ 1.25x").verdict,
        Verdict::NotMet
    );
    assert_eq!(
        goal(&goals, "rtt spin p50 ≥ 1.5x below UDS busy").verdict,
        Verdict::NotMet
    );
    // The blocking rows are absent: their goals cannot be judged, and say so.
    let block = goal(&goals, "rtt blocking p50");
    assert_eq!(block.verdict, Verdict::NotEvaluable);
    assert!(block.measured.contains("missing"), "{}", block.measured);
}

#[test]
fn the_zero_miss_goal_needs_sixty_seconds_and_no_miss() {
    let loop_row = |secs: f64, misses: u64| {
        vec![
            row("wake_hybrid_1khz", &[50; 10])
                .with("duration_s", secs)
                .with("deadline_misses", misses)
                .with("steal_ms", 20),
        ]
    };
    let verdict = |secs, misses| {
        let goals = report::goals(&loop_row(secs, misses), secs < 59.0);
        let g = goal(&goals, "wake_hybrid_1khz: zero deadline misses");
        (g.verdict, g.measured.clone())
    };
    assert_eq!(verdict(60.0, 0).0, Verdict::Met);
    let (v, measured) = verdict(60.0, 3);
    assert_eq!(v, Verdict::NotMet);
    assert!(
        measured.contains("3 misses in 60 s (20 ms stolen"),
        "{measured}"
    );
    assert_eq!(
        verdict(5.0, 0).0,
        Verdict::NotEvaluable,
        "a quick run is too short"
    );
}
