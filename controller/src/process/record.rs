//! The controller's own recording: one row per cycle (timing, the state it answered, the
//! command) in a buffer preallocated before the loop, the stale-state episodes, and the end
//! report. Written once, after the loop (`controller.csv`, `controller.json`).

use funnelrt_shared::bounded_log::{BoundedLog, CsvRow};
use funnelrt_shared::msg::{NO_SEQ, REJECT_KINDS, Reject};
use funnelrt_shared::signals::{Command, ControlStatus, Measurement};
use funnelrt_shared::time::Nanos;
use serde::Serialize;
use std::fmt::Write as _;

use super::counters::Counters;

/// One controller cycle.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CycleRecord<const N: usize, const M: usize> {
    /// Cycle number (= the published input's seq).
    pub cycle: u64,
    /// Absolute deadline (CLOCK_MONOTONIC ns).
    pub deadline: Nanos,
    /// Actual wake-up.
    pub wake: Nanos,
    /// When the input was published.
    pub publish: Nanos,
    /// Seq of the state answered, [`NO_SEQ`] when the safe input answered none.
    pub state_seq: u64,
    /// Simulated time of that state.
    pub state_t: Nanos,
    /// When the plant published that state.
    pub state_stamp: Nanos,
    /// Status bits of the command.
    pub status: ControlStatus,
    /// The command published.
    pub command: Command<M>,
    /// The measurement the law last ran on (held while no new state arrives).
    pub meas: Measurement<N, M>,
    /// Measured ‖e‖ (NaN without a state).
    pub e_norm: f64,
    /// Funnel radius at the state's time (NaN without a state).
    pub funnel: f64,
}

/// Cycle rows in a buffer that never grows inside the loop.
pub type CycleLog<const N: usize, const M: usize> = BoundedLog<CycleRecord<N, M>>;

impl<const N: usize, const M: usize> CsvRow for CycleRecord<N, M> {
    /// The CSV header: times in ns on CLOCK_MONOTONIC, `state_seq` empty when none; `mq`,
    /// `mv`, `my` are the measurement the law last ran on.
    fn header() -> String {
        let mut h = String::from(
            "cycle,deadline_ns,wake_ns,publish_ns,state_seq,state_t_ns,state_stamp_ns,status",
        );
        for prefix in ["u", "uff", "ufb"] {
            for i in 1..=M {
                let _ = write!(h, ",{prefix}{i}");
            }
        }
        h.push_str(",e_norm,funnel");
        for (prefix, count) in [("mq", N), ("mv", N), ("my", M)] {
            for i in 1..=count {
                let _ = write!(h, ",{prefix}{i}");
            }
        }
        h
    }

    fn write_row(&self, line: &mut String) {
        let seq = if self.state_seq == NO_SEQ {
            String::new()
        } else {
            self.state_seq.to_string()
        };
        let _ = write!(
            line,
            "{},{},{},{},{seq},{},{},{}",
            self.cycle,
            self.deadline.0,
            self.wake.0,
            self.publish.0,
            self.state_t.0,
            self.state_stamp.0,
            self.status.0
        );
        for v in [&self.command.u, &self.command.u_ff, &self.command.u_fb] {
            for x in v.iter() {
                let _ = write!(line, ",{x}");
            }
        }
        let _ = write!(line, ",{},{}", self.e_norm, self.funnel);
        for x in self
            .meas
            .q
            .iter()
            .chain(self.meas.v.iter())
            .chain(self.meas.y.iter())
        {
            let _ = write!(line, ",{x}");
        }
    }
}

/// A stretch of cycles in which the plant's state was stale (plant dead or late).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
pub struct StaleEpisode {
    /// The last valid state before it.
    pub last_state_seq: u64,
    /// When that state was published (CLOCK_MONOTONIC ns).
    #[serde(serialize_with = "nanos")]
    pub last_state_stamp: Nanos,
    /// First cycle that commanded the safe input.
    pub detected_cycle: u64,
    /// That cycle's deadline (CLOCK_MONOTONIC ns).
    #[serde(serialize_with = "nanos")]
    pub detected_at: Nanos,
    /// First cycle with a valid new state again, if any.
    pub recovered_cycle: Option<u64>,
    /// Deadlines the controller missed from the detection to the recovery (or the end): the
    /// misses of this episode, not of the whole run.
    pub deadline_misses: u64,
}

fn nanos<S: serde::Serializer>(n: &Nanos, s: S) -> Result<S::Ok, S::Error> {
    s.serialize_i64(n.0)
}

/// Stale episodes, bounded (further episodes are counted, not stored).
#[derive(Clone, Debug, PartialEq)]
pub struct StaleLog {
    episodes: Vec<StaleEpisode>,
    not_stored: u64,
}

impl StaleLog {
    /// Room for `n` episodes.
    pub fn with_capacity(n: usize) -> Self {
        Self {
            episodes: Vec::with_capacity(n),
            not_stored: 0,
        }
    }

    /// Starts an episode.
    ///
    /// # Allocation
    /// None.
    pub fn open(&mut self, episode: StaleEpisode) {
        if self.episodes.len() < self.episodes.capacity() {
            self.episodes.push(episode);
        } else {
            self.not_stored += 1;
        }
    }

    /// Sets the open episode's deadline misses to `misses` (those since its detection).
    ///
    /// # Allocation
    /// None.
    pub fn count_misses(&mut self, misses: u64) {
        if let Some(last) = self.episodes.last_mut()
            && last.recovered_cycle.is_none()
        {
            last.deadline_misses = misses;
        }
    }

    /// Ends the open episode at `cycle`.
    pub fn close(&mut self, cycle: u64) {
        if let Some(last) = self.episodes.last_mut()
            && last.recovered_cycle.is_none()
        {
            last.recovered_cycle = Some(cycle);
        }
    }

    /// The episodes stored.
    pub fn episodes(&self) -> &[StaleEpisode] {
        &self.episodes
    }
}

/// `controller.json`: what the controller process reports at its end.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct ControllerReport {
    /// Control period (ns).
    pub period_ns: i64,
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ran the law on a new state.
    pub law_cycles: u64,
    /// Cycles before the first state (safe input).
    pub waiting_cycles: u64,
    /// Cycles with a stale state after first contact (open loop or the safe input).
    pub stale_cycles: u64,
    /// Of the stale cycles, those that commanded the feedforward open loop (grace period).
    pub open_loop_cycles: u64,
    /// Inputs published after the next deadline.
    pub deadline_misses: u64,
    /// Rejected states by reason.
    pub rejected: std::collections::BTreeMap<&'static str, u64>,
    /// Plant sessions seen.
    pub plant_sessions: u64,
    /// Valid new states refused as aged: their sequence lagged the periods since the last
    /// accepted state (a backlog after a network outage, `docs/protocol.md`).
    pub aged_states: u64,
    /// Failed sends or receives.
    pub io_faults: u64,
    /// States after a gap on which the law was resumed: its filters started over from the
    /// measurement instead of integrating across the gap (`docs/faults.md`).
    pub resumes: u64,
    /// Log rows that did not fit the preallocated log.
    pub log_rows_dropped: u64,
    /// Stale-state episodes.
    pub stale_episodes: Vec<StaleEpisode>,
    /// Whether a state with t ≥ the horizon end was answered.
    pub completed: bool,
    /// Why the loop ended.
    pub end_reason: String,
    /// Real-time settings that could not be applied.
    pub rt_warnings: Vec<String>,
    /// The law's setup certificate (`docs/funnel-feedback.md` §5a, §6), copied into the run's
    /// `summary.json` by the launcher.
    pub certificate: Option<serde_json::Value>,
    /// The first cycle at which the law measured one of its levels on or outside its funnel.
    pub first_breach: Option<crate::funnel::FirstBreach>,
}

impl ControllerReport {
    /// The report of a finished loop.
    pub fn new(
        period: Nanos,
        counters: &Counters,
        log_dropped: u64,
        stale: &StaleLog,
        completed: bool,
        end_reason: &str,
        rt_warnings: Vec<String>,
    ) -> Self {
        let rejected = Reject::ALL
            .iter()
            .map(|r| (r.name(), counters.rejected[*r as usize]))
            .collect();
        debug_assert_eq!(Reject::ALL.len(), REJECT_KINDS);
        Self {
            period_ns: period.0,
            cycles: counters.cycles,
            law_cycles: counters.law_cycles,
            waiting_cycles: counters.waiting_cycles,
            stale_cycles: counters.stale_cycles,
            open_loop_cycles: counters.open_loop_cycles,
            deadline_misses: counters.deadline_misses,
            rejected,
            plant_sessions: counters.sessions,
            aged_states: counters.aged_states,
            io_faults: counters.io_faults,
            resumes: counters.resumes,
            log_rows_dropped: log_dropped,
            stale_episodes: stale.episodes().to_vec(),
            completed,
            end_reason: end_reason.to_owned(),
            rt_warnings,
            certificate: None,
            first_breach: None,
        }
    }

    /// Human-readable lines about faults (empty when there were none).
    pub fn fault_lines(&self) -> Vec<String> {
        let mut lines = Vec::new();
        const SHOWN: usize = 5;
        for ep in self.stale_episodes.iter().take(SHOWN) {
            let late = (ep.detected_at - ep.last_state_stamp).0 as f64 / self.period_ns as f64;
            lines.push(format!(
                "plant state stale after state {} : stale handling (open loop, then the safe input) from cycle {} ({late:.1} periods \
                 after that state was published){}",
                ep.last_state_seq,
                ep.detected_cycle,
                match ep.recovered_cycle {
                    Some(c) => format!(", state resumed at cycle {c}"),
                    None => ", never resumed".into(),
                }
            ));
        }
        if self.stale_episodes.len() > SHOWN {
            lines.push(format!(
                "... {} more stale episodes ({} stale cycles in all; controller.json lists them)",
                self.stale_episodes.len() - SHOWN,
                self.stale_cycles
            ));
        }
        let rejected: u64 = self.rejected.values().sum();
        if rejected > 0 {
            let parts: Vec<String> = self
                .rejected
                .iter()
                .filter(|(_, n)| **n > 0)
                .map(|(k, n)| format!("{k} {n}"))
                .collect();
            lines.push(format!(
                "rejected {rejected} plant state(s): {}",
                parts.join(", ")
            ));
        }
        if self.deadline_misses > 0 {
            lines.push(format!("{} deadline miss(es)", self.deadline_misses));
        }
        if self.io_faults > 0 {
            lines.push(format!("{} IPC send/receive fault(s)", self.io_faults));
        }
        lines
    }
}
