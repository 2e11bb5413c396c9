//! What the monitor shows, folded from the telemetry and plant samples: the recent ‖e‖ against
//! the funnel, the minimum margin so far, the latest gains and counters, a wake-up lateness
//! histogram, the plant's status bits, and how many samples the reader saw against how many
//! the controller published (gaps in `seq` within a controller session).

use std::collections::VecDeque;

use funnelrt_shared::msg::{ControllerTelemetry, NO_SEQ, PlantStatus, Reject, StateMsg};
use funnelrt_shared::signals::ControlStatus;

use super::summary::RunFigures;

/// Upper edges of the lateness histogram's bins (µs); the last bin holds everything above.
pub const LATENESS_EDGES_US: [f64; 8] = [2.0, 5.0, 10.0, 20.0, 50.0, 100.0, 200.0, 1000.0];

/// Seconds of ‖e‖ and funnel kept for the chart.
pub const WINDOW_S: f64 = 5.0;

/// One point of the chart: state time (s), ‖e‖ (m), funnel radius (m).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Point {
    /// Time of the state the controller used (s).
    pub t: f64,
    /// ‖e‖ (m).
    pub e_norm: f64,
    /// Funnel radius (m).
    pub funnel: f64,
}

/// The monitor's picture of a run.
#[derive(Clone, Debug, Default)]
pub struct View {
    /// Recent points, oldest first, at most [`WINDOW_S`] of state time.
    pub points: VecDeque<Point>,
    /// The newest telemetry sample.
    pub latest: Option<ControllerTelemetry>,
    /// The newest plant state.
    pub plant: Option<StateMsg>,
    /// Plant steps seen with each status bit: safe input, rejected input, late input,
    /// integration failed (in [`PLANT_BITS`] order).
    pub plant_bits_seen: [u64; 4],
    /// Minimum of 1 − ‖e‖/radius so far, and the state time (s) where it was reached.
    pub min_margin: Option<(f64, f64)>,
    /// Wake-up lateness counts per bin of [`LATENESS_EDGES_US`] (one more bin for above).
    pub lateness: [u64; LATENESS_EDGES_US.len() + 1],
    /// The largest wake-up lateness seen (µs).
    pub max_lateness_us: f64,
    /// Telemetry samples received.
    pub received: u64,
    /// Telemetry samples published while attached but not seen (gaps in `seq`).
    pub missed: u64,
    /// Controller sessions seen (more than 1 after a controller restart).
    pub sessions: u64,
    /// The plant state (`state_seq`) answered by the first sample seen that answered one: above
    /// 0 when the monitor attached after the law had run, so its figures cover only the
    /// samples since then (states are answered in order, so with 0 none was missed before).
    pub first_state_seq: Option<u64>,
    /// The run's own figures from its `summary.json`, once the run has ended and written it.
    pub run_figures: Option<RunFigures>,
}

/// The plant status bits the view counts, with their names.
pub const PLANT_BITS: [(PlantStatus, &str); 4] = [
    (PlantStatus::SAFE_INPUT, "safe_input"),
    (PlantStatus::INPUT_REJECTED, "input_rejected"),
    (PlantStatus::LATE_INPUT, "late_input"),
    (PlantStatus::INTEGRATION_FAILED, "integration_failed"),
];

/// The controller status bits, with their names, for the display.
pub const CONTROL_BITS: [(ControlStatus, &str); 7] = [
    (ControlStatus::FUNNEL_BREACH, "breach"),
    (ControlStatus::BAD_MEASUREMENT, "bad_measurement"),
    (ControlStatus::OUTSIDE_TABLE, "outside_table"),
    (ControlStatus::STALE_MEASUREMENT, "stale"),
    (ControlStatus::GAIN_SATURATED, "gain_saturated"),
    (ControlStatus::OPEN_LOOP, "open_loop"),
    (ControlStatus::INPUT_SATURATED, "input_saturated"),
];

impl View {
    /// Folds in one telemetry sample.
    pub fn telemetry(&mut self, s: &ControllerTelemetry) {
        match &self.latest {
            Some(prev) if prev.session == s.session => {
                if s.seq > prev.seq {
                    self.missed += s.seq - prev.seq - 1;
                }
            }
            _ => self.sessions += 1,
        }
        self.received += 1;
        if s.state_seq != NO_SEQ {
            self.first_state_seq.get_or_insert(s.state_seq);
        }
        self.latest = Some(*s);
        let late_us = s.lateness.0 as f64 / 1e3;
        let bin = LATENESS_EDGES_US
            .iter()
            .position(|&edge| late_us <= edge)
            .unwrap_or(LATENESS_EDGES_US.len());
        self.lateness[bin] += 1;
        self.max_lateness_us = self.max_lateness_us.max(late_us);
        if s.state_seq == NO_SEQ || !(s.e_norm.is_finite() && s.funnel > 0.0) {
            return;
        }
        let t = s.t.as_secs_f64();
        let margin = 1.0 - s.e_norm / s.funnel;
        if self.min_margin.is_none_or(|(m, _)| margin < m) {
            self.min_margin = Some((margin, t));
        }
        // A restarted run starts over in time: drop what lies ahead of the new point.
        while self.points.back().is_some_and(|p| p.t > t) {
            self.points.pop_back();
        }
        self.points.push_back(Point {
            t,
            e_norm: s.e_norm,
            funnel: s.funnel,
        });
        while self.points.front().is_some_and(|p| p.t < t - WINDOW_S) {
            self.points.pop_front();
        }
    }

    /// Folds in one plant state.
    pub fn plant(&mut self, s: &StateMsg) {
        let status = PlantStatus(s.status);
        for (count, (bit, _)) in self.plant_bits_seen.iter_mut().zip(PLANT_BITS) {
            if status.contains(bit) {
                *count += 1;
            }
        }
        self.plant = Some(*s);
    }

    /// Whether the figures folded from the samples cover the whole run so far: the answer to
    /// the plant's first state was seen, no sample was missed, and the controller did not
    /// restart. Otherwise they cover only the samples seen since the monitor attached, and
    /// the screen says so.
    pub fn covers_whole_run(&self) -> bool {
        self.first_state_seq == Some(0) && self.missed == 0 && self.sessions <= 1
    }

    /// The share of published samples the reader saw while attached (1 before any).
    pub fn coverage(&self) -> f64 {
        let published = self.received + self.missed;
        if published == 0 {
            1.0
        } else {
            self.received as f64 / published as f64
        }
    }

    /// The lateness below which `q` (0..1) of the samples lie, as the upper edge of its bin
    /// (µs; the largest seen for the last bin). `None` before any sample.
    pub fn lateness_quantile_bound_us(&self, q: f64) -> Option<f64> {
        let total: u64 = self.lateness.iter().sum();
        if total == 0 {
            return None;
        }
        let rank = (q * total as f64).ceil() as u64;
        let mut seen = 0;
        for (i, count) in self.lateness.iter().enumerate() {
            seen += count;
            if seen >= rank {
                return Some(
                    LATENESS_EDGES_US
                        .get(i)
                        .copied()
                        .unwrap_or(self.max_lateness_us),
                );
            }
        }
        Some(self.max_lateness_us)
    }
}

/// The names of the bits set in `status` among `bits`, joined by `+`, or `ok`.
pub fn bit_names<S: Copy>(status: u32, bits: &[(S, &str)], raw: impl Fn(S) -> u32) -> String {
    let names: Vec<&str> = bits
        .iter()
        .filter(|(b, _)| status & raw(*b) != 0)
        .map(|(_, n)| *n)
        .collect();
    if names.is_empty() {
        "ok".into()
    } else {
        names.join("+")
    }
}

/// The names of the controller status bits set in `status`.
pub fn control_bits(status: u32) -> String {
    bit_names(status, &CONTROL_BITS, |b| b.0)
}

/// The rejected states by reason, `reason:count` for the reasons with a count (comma-separated;
/// `none` when no state was rejected).
pub fn rejected_reasons(by_reason: &[u32]) -> String {
    let named: Vec<String> = Reject::ALL
        .iter()
        .zip(by_reason)
        .filter(|(_, n)| **n > 0)
        .map(|(r, n)| format!("{}:{n}", r.name()))
        .collect();
    if named.is_empty() {
        "none".into()
    } else {
        named.join(",")
    }
}

/// The names of the plant status bits set in `status`.
pub fn plant_bits(status: u32) -> String {
    bit_names(status, &PLANT_BITS, |b| b.0)
}

#[cfg(test)]
mod tests {
    use super::*;
    use funnelrt_shared::time::Nanos;

    fn sample(
        session: u64,
        seq: u64,
        e_norm: f64,
        funnel: f64,
        lateness_ns: i64,
    ) -> ControllerTelemetry {
        ControllerTelemetry {
            session,
            seq,
            state_seq: seq,
            t: Nanos(seq as i64 * 1_000_000),
            e_norm,
            funnel,
            lateness: Nanos(lateness_ns),
            ..ControllerTelemetry::default()
        }
    }

    #[test]
    fn rejected_reasons_name_the_counted_reasons_in_order() {
        assert_eq!(rejected_reasons(&[0; 8]), "none");
        assert_eq!(
            rejected_reasons(&[0, 0, 2, 1, 0, 0, 0, 0]),
            "non_finite:2,out_of_range:1"
        );
        assert_eq!(
            rejected_reasons(&[1, 0, 0, 0, 3, 0, 0, 0]),
            "schema_version:1,seq_backwards:3"
        );
    }

    #[test]
    fn gaps_in_seq_count_as_missed_within_a_session_only() {
        let mut v = View::default();
        for seq in [0, 1, 2, 5, 6] {
            v.telemetry(&sample(7, seq, 0.1, 1.0, 1000));
        }
        assert_eq!((v.received, v.missed), (5, 2));
        // A restarted controller starts a new session at seq 0: no gap, a new session.
        v.telemetry(&sample(8, 0, 0.1, 1.0, 1000));
        assert_eq!((v.received, v.missed, v.sessions), (6, 2, 2));
        assert!((v.coverage() - 6.0 / 8.0).abs() < 1e-12);
    }

    #[test]
    fn figures_cover_the_whole_run_only_when_the_first_cycle_was_seen_and_none_missed() {
        let mut v = View::default();
        v.telemetry(&sample(1, 0, 0.1, 1.0, 0));
        v.telemetry(&sample(1, 1, 0.1, 1.0, 0));
        assert!(v.covers_whole_run());
        v.telemetry(&sample(1, 3, 0.1, 1.0, 0));
        assert!(!v.covers_whole_run(), "a cycle was missed");
        let mut late = View::default();
        late.telemetry(&sample(1, 500, 0.1, 1.0, 0));
        assert!(!late.covers_whole_run(), "attached at cycle 500");
        // Cycles before the first state carry no margin: attaching after some of them is
        // still the whole run.
        let mut early = View::default();
        let mut waiting = sample(1, 7, f64::NAN, 1.0, 0);
        waiting.state_seq = NO_SEQ;
        early.telemetry(&waiting);
        let mut first = sample(1, 8, 0.1, 1.0, 0);
        first.state_seq = 0;
        early.telemetry(&first);
        assert!(early.covers_whole_run());
    }

    #[test]
    fn min_margin_is_the_smallest_one_minus_error_over_radius() {
        let mut v = View::default();
        v.telemetry(&sample(1, 0, 0.5, 1.0, 0));
        v.telemetry(&sample(1, 1, 0.9, 1.0, 0));
        v.telemetry(&sample(1, 2, 0.2, 1.0, 0));
        let (m, t) = v.min_margin.unwrap();
        assert!((m - 0.1).abs() < 1e-12 && (t - 0.001).abs() < 1e-12);
    }

    #[test]
    fn lateness_bins_hold_each_sample_once_and_quantiles_follow_the_edges() {
        let mut v = View::default();
        for (i, late_us) in [1.0, 3.0, 3.0, 7.0, 5000.0].into_iter().enumerate() {
            v.telemetry(&sample(1, i as u64, 0.1, 1.0, (late_us * 1e3) as i64));
        }
        assert_eq!(v.lateness.iter().sum::<u64>(), 5);
        assert_eq!(v.lateness[0], 1);
        assert_eq!(v.lateness[1], 2);
        assert_eq!(v.lateness[LATENESS_EDGES_US.len()], 1);
        assert_eq!(v.lateness_quantile_bound_us(0.5), Some(5.0));
        assert_eq!(v.lateness_quantile_bound_us(1.0), Some(5000.0));
    }

    #[test]
    fn the_window_keeps_the_last_seconds_of_state_time() {
        let mut v = View::default();
        for seq in 0..8000 {
            v.telemetry(&sample(1, seq, 0.1, 1.0, 0));
        }
        let (first, last) = (v.points.front().unwrap().t, v.points.back().unwrap().t);
        assert!((last - 7.999).abs() < 1e-9 && last - first <= WINDOW_S + 1e-9);
    }

    #[test]
    fn status_bits_are_named() {
        assert_eq!(plant_bits(0), "ok");
        assert_eq!(
            plant_bits(PlantStatus::SAFE_INPUT.0 | PlantStatus::LATE_INPUT.0),
            "safe_input+late_input"
        );
        assert_eq!(control_bits(ControlStatus::STALE_MEASUREMENT.0), "stale");
    }
}
