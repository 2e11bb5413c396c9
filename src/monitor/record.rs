//! The monitor's text outputs: the telemetry CSV (`--csv`, one row per sample seen) and the
//! `--plain` line (one per refresh, `key=value` fields separated by spaces).

use std::fmt::Write as _;
use std::io::Write;

use funnelrt_shared::msg::{ControllerTelemetry, MAX_IO, REJECT_KINDS, Reject};

use super::view::{View, control_bits, plant_bits, rejected_reasons};

/// The CSV header: times in ns, `t_s` the state time in s, `e1..` the error entries (m),
/// `gain1..` the law's gains (NaN where it reports none).
pub fn csv_header() -> String {
    let mut h = String::from(
        "session,seq,state_seq,t_s,status,e_norm,funnel,lateness_ns,compute_ns,period_ns,\
         deadline_misses,stale_cycles,rejected",
    );
    for r in Reject::ALL {
        let _ = write!(h, ",rejected_{}", r.name());
    }
    for prefix in ["e", "gain"] {
        for i in 1..=MAX_IO {
            let _ = write!(h, ",{prefix}{i}");
        }
    }
    h
}

/// Writes one telemetry sample as a CSV row (`state_seq` empty when the cycle used no state).
pub fn write_csv_row(out: &mut impl Write, s: &ControllerTelemetry) -> std::io::Result<()> {
    let state_seq = if s.state_seq == funnelrt_shared::msg::NO_SEQ {
        String::new()
    } else {
        s.state_seq.to_string()
    };
    write!(
        out,
        "{},{},{state_seq},{},{},{},{},{},{},{},{},{},{}",
        s.session,
        s.seq,
        s.t.as_secs_f64(),
        s.status,
        s.e_norm,
        s.funnel,
        s.lateness.0,
        s.compute.0,
        s.period.0,
        s.deadline_misses,
        s.stale_cycles,
        s.rejected
    )?;
    for n in &s.rejected_by_reason[..REJECT_KINDS] {
        write!(out, ",{n}")?;
    }
    for x in s.e.iter().chain(s.gains.iter()) {
        write!(out, ",{x}")?;
    }
    writeln!(out)
}

/// A figure for a `--plain` field: `-` where nothing is known (no NaN in the line).
fn known(x: f64, digits: usize) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.digits$}")
    }
}

/// `x` in the plain line's scientific notation, or `-` when not known (NaN): a stale or
/// open-loop cycle measures no error, and its telemetry's `e_norm` and `funnel` are NaN.
fn known_exp(x: f64) -> String {
    if x.is_nan() {
        "-".into()
    } else {
        format!("{x:.4e}")
    }
}

/// The law's gains of `s`, comma-separated, without the unused slots (NaN); `none` when the
/// law reports none.
fn gains_field(s: &ControllerTelemetry) -> String {
    let gains: Vec<String> = s
        .gains
        .iter()
        .filter(|g| !g.is_nan())
        .map(|g| format!("{g:.4e}"))
        .collect();
    if gains.is_empty() {
        "none".into()
    } else {
        gains.join(",")
    }
}

/// The `--plain` line for the view: `key=value` fields, `-` where nothing is known yet.
/// `late_max_us` is the largest lateness since the previous line (NaN: no sample since).
/// `min_margin_over` says what the minimum covers: `whole_run`, or `since_attach` when the
/// monitor attached late or missed samples.
pub fn plain_line(view: &View, late_max_us: f64) -> String {
    let Some(s) = &view.latest else {
        return format!("waiting=telemetry received=0 missed={}", view.missed);
    };
    let (min_margin, min_margin_t) = view.min_margin.unwrap_or((f64::NAN, f64::NAN));
    let plant = view
        .plant
        .map_or("none".to_owned(), |p| plant_bits(p.status));
    format!(
        "t={:.3} cycle={} e_norm={} funnel={} min_margin={} min_margin_t={} \
         min_margin_over={} gains={} late_max_us={} late_p99_bin_us={} misses={} stale={} \
         rejected={} rejected_by={} status={} plant={} received={} missed={} coverage={:.4}",
        s.t.as_secs_f64(),
        s.seq,
        known_exp(s.e_norm),
        known_exp(s.funnel),
        known(min_margin, 4),
        known(min_margin_t, 3),
        if view.covers_whole_run() {
            "whole_run"
        } else {
            "since_attach"
        },
        gains_field(s),
        known(late_max_us, 1),
        known(view.lateness_quantile_bound_us(0.99).unwrap_or(f64::NAN), 0),
        s.deadline_misses,
        s.stale_cycles,
        s.rejected,
        rejected_reasons(&s.rejected_by_reason),
        control_bits(s.status),
        plant,
        view.received,
        view.missed,
        view.coverage(),
    )
}

/// The `--plain` line printed when a run has ended: the run's own figures from its
/// `summary.json` (`summary=none` when it did not appear in time).
pub fn plain_end_line(view: &View) -> String {
    match &view.run_figures {
        Some(f) => format!(
            "ended=run run_min_margin={} run_max_e={} run_max_u={} first_exit={} completed={} \
             run_deadline_misses={} summary={}",
            known(f.min_margin, 4),
            known(f.max_e, 4),
            known(f.max_u, 4),
            known(f.first_exit.unwrap_or(f64::NAN), 3),
            f.completed,
            f.deadline_misses,
            f.path.display()
        ),
        None => "ended=run summary=none".into(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use funnelrt_shared::time::Nanos;

    #[test]
    fn a_csv_row_has_as_many_fields_as_the_header() {
        let s = ControllerTelemetry {
            seq: 3,
            state_seq: 2,
            t: Nanos(2_000_000),
            e_norm: 0.01,
            funnel: 0.1,
            ..ControllerTelemetry::default()
        };
        let mut row = Vec::new();
        write_csv_row(&mut row, &s).unwrap();
        let row = String::from_utf8(row).unwrap();
        assert_eq!(
            row.trim_end().split(',').count(),
            csv_header().split(',').count()
        );
        assert!(row.starts_with("0,3,2,0.002,"));
    }

    #[test]
    fn the_plain_line_is_key_value_pairs() {
        let mut view = View::default();
        view.telemetry(&ControllerTelemetry {
            seq: 1,
            state_seq: 1,
            e_norm: 0.01,
            funnel: 0.1,
            ..ControllerTelemetry::default()
        });
        let line = plain_line(&view, 3.0);
        for field in line.split(' ') {
            let (k, v) = field.split_once('=').expect("key=value");
            assert!(!k.is_empty() && !v.is_empty(), "{field}");
        }
        assert!(line.contains("cycle=1 ") && line.contains("min_margin=0.9000"));
        // The law reports no gains here (all slots NaN), and no lateness: no NaN printed.
        assert!(!line.contains("NaN"), "{line}");
        assert!(line.contains("gains=none ") && line.contains("min_margin_over=since_attach"));
    }

    #[test]
    fn the_plain_line_lists_only_the_gains_in_use() {
        let mut s = ControllerTelemetry {
            seq: 0,
            state_seq: 0,
            e_norm: 0.01,
            funnel: 0.1,
            ..ControllerTelemetry::default()
        };
        s.gains = [2.0, 0.5, f64::NAN, f64::NAN];
        let mut view = View::default();
        view.telemetry(&s);
        let line = plain_line(&view, 1.0);
        assert!(line.contains("gains=2.0000e0,5.0000e-1 "), "{line}");
        assert!(line.contains("min_margin_over=whole_run"), "{line}");
    }

    #[test]
    fn a_cycle_without_a_measured_error_prints_dashes_not_nan() {
        let mut view = View::default();
        view.telemetry(&ControllerTelemetry {
            seq: 4,
            state_seq: 3,
            e_norm: f64::NAN,
            funnel: f64::NAN,
            ..ControllerTelemetry::default()
        });
        let line = plain_line(&view, 1.0);
        assert!(line.contains(" e_norm=- funnel=- "), "{line}");
        assert!(!line.contains("NaN"), "{line}");
    }
}
