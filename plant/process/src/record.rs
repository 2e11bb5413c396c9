//! The plant process's recording: one row per published state (the true state, the input
//! applied over the following hold interval, timing), preallocated, written after the loop as
//! `plant.csv`; the launcher turns it into `run.csv` with the same recorder as `simulate`.

use std::fmt::Write as _;
use std::io::{self, BufRead};

use funnelrt_shared::bounded_log::{BoundedLog, CsvRow};

use funnelrt_shared::model::Vector;
use funnelrt_shared::msg::{NO_SEQ, PlantStatus, Reject};
use funnelrt_shared::signals::{Command, ControlStatus};
use funnelrt_shared::time::Nanos;
use serde::Serialize;

use crate::counters::PlantCounters;

/// One plant period.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantRecord<const N: usize, const M: usize> {
    /// Seq of the state published at the start of the period.
    pub seq: u64,
    /// Its simulated time.
    pub t: Nanos,
    /// When it was published (CLOCK_MONOTONIC ns).
    pub published: Nanos,
    /// When the input for the period was read.
    pub input_read: Nanos,
    /// Status of the period (safe, late, rejected input).
    pub status: PlantStatus,
    /// Seq of the input applied, [`NO_SEQ`] for the safe input.
    pub input_seq: u64,
    /// Seq of the state that input answered, [`NO_SEQ`] if none.
    pub answered_state_seq: u64,
    /// True coordinates at `t`.
    pub q: Vector<N>,
    /// True velocities at `t`.
    pub v: Vector<N>,
    /// True output at `t`.
    pub y: Vector<M>,
    /// ‖g(q)‖₂ at `t`.
    pub g_norm: f64,
    /// ‖G(q)v‖₂ at `t`.
    pub gv_norm: f64,
    /// The command applied over [t, t + T) (u) with its parts as the controller sent them.
    pub command: Command<M>,
}

/// Plant rows in a buffer that never grows inside the loop.
pub type PlantLog<const N: usize, const M: usize> = BoundedLog<PlantRecord<N, M>>;

fn seq_field(seq: u64) -> String {
    if seq == NO_SEQ {
        String::new()
    } else {
        seq.to_string()
    }
}

impl<const N: usize, const M: usize> CsvRow for PlantRecord<N, M> {
    /// The CSV header (times in ns; seqs empty when none).
    fn header() -> String {
        let mut h =
            String::from("seq,t_ns,published_ns,input_read_ns,status,input_seq,answered_state_seq");
        for (prefix, count) in [("q", N), ("v", N), ("y", M)] {
            for i in 1..=count {
                let _ = write!(h, ",{prefix}{i}");
            }
        }
        h.push_str(",g_norm,gv_norm");
        for prefix in ["u", "uff", "ufb"] {
            for i in 1..=M {
                let _ = write!(h, ",{prefix}{i}");
            }
        }
        h.push_str(",control_status");
        h
    }

    fn write_row(&self, line: &mut String) {
        let _ = write!(
            line,
            "{},{},{},{},{},{},{}",
            self.seq,
            self.t.0,
            self.published.0,
            self.input_read.0,
            self.status.0,
            seq_field(self.input_seq),
            seq_field(self.answered_state_seq)
        );
        for x in self.q.iter().chain(self.v.iter()).chain(self.y.iter()) {
            let _ = write!(line, ",{x}");
        }
        let _ = write!(line, ",{},{}", self.g_norm, self.gv_norm);
        for v in [&self.command.u, &self.command.u_ff, &self.command.u_fb] {
            for x in v.iter() {
                let _ = write!(line, ",{x}");
            }
        }
        let _ = write!(line, ",{}", self.command.status.0);
    }
}

/// Reads a `plant.csv` written by [`BoundedLog::write_csv`] (for the launcher and the tests).
pub fn read_plant_csv<const N: usize, const M: usize>(
    input: impl BufRead,
) -> io::Result<PlantLog<N, M>> {
    let bad = |line: usize, what: &str| {
        io::Error::new(
            io::ErrorKind::InvalidData,
            format!("plant.csv line {line}: {what}"),
        )
    };
    let mut rows = Vec::new();
    for (i, line) in input.lines().enumerate() {
        let line = line?;
        if i == 0 {
            if line != PlantLog::<N, M>::header() {
                return Err(bad(1, "header does not match this model's dimensions"));
            }
            continue;
        }
        let f: Vec<&str> = line.split(',').collect();
        if f.len() != 7 + 2 * N + M + 2 + 3 * M + 1 {
            return Err(bad(i + 1, "wrong number of fields"));
        }
        let int =
            |s: &str| -> io::Result<i64> { s.parse().map_err(|_| bad(i + 1, "not an integer")) };
        let seq = |s: &str| -> io::Result<u64> {
            if s.is_empty() {
                Ok(NO_SEQ)
            } else {
                s.parse().map_err(|_| bad(i + 1, "not a sequence number"))
            }
        };
        let num =
            |s: &str| -> io::Result<f64> { s.parse().map_err(|_| bad(i + 1, "not a number")) };
        let nums = |from: usize, count: usize| -> io::Result<Vec<f64>> {
            f[from..from + count].iter().map(|s| num(s)).collect()
        };
        let mut at = 7;
        let q = Vector::<N>::from_column_slice(&nums(at, N)?);
        at += N;
        let v = Vector::<N>::from_column_slice(&nums(at, N)?);
        at += N;
        let y = Vector::<M>::from_column_slice(&nums(at, M)?);
        at += M;
        let (g_norm, gv_norm) = (num(f[at])?, num(f[at + 1])?);
        at += 2;
        let u = Vector::<M>::from_column_slice(&nums(at, M)?);
        let u_ff = Vector::<M>::from_column_slice(&nums(at + M, M)?);
        let u_fb = Vector::<M>::from_column_slice(&nums(at + 2 * M, M)?);
        at += 3 * M;
        rows.push(PlantRecord {
            seq: int(f[0])? as u64,
            t: Nanos(int(f[1])?),
            published: Nanos(int(f[2])?),
            input_read: Nanos(int(f[3])?),
            status: PlantStatus(int(f[4])? as u32),
            input_seq: seq(f[5])?,
            answered_state_seq: seq(f[6])?,
            q,
            v,
            y,
            g_norm,
            gv_norm,
            command: Command {
                u,
                u_ff,
                u_fb,
                status: ControlStatus(int(f[at])? as u32),
                tracking: None,
            },
        });
    }
    Ok(PlantLog::from_rows(rows))
}

/// `plant.json`: what the plant process reports at its end.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct PlantReport {
    /// Hold interval (ns).
    pub period_ns: i64,
    /// Steps integrated.
    pub steps: u64,
    /// Steps with the safe input.
    pub safe_steps: u64,
    /// Steps whose input answered an older state than the one just published.
    pub late_inputs: u64,
    /// Steps on the safe input because the newest input answered a state older than the input
    /// timeout (held up on the way; `PlantCounters::aged_inputs`).
    pub aged_inputs: u64,
    /// States not published because the plant was more than its input timeout behind its grid
    /// (a catch-up after a pause; `PlantCounters::superseded_states`).
    pub superseded_states: u64,
    /// Rejected inputs by reason.
    pub rejected: std::collections::BTreeMap<&'static str, u64>,
    /// Controller sessions seen.
    pub controller_sessions: u64,
    /// Failed sends or receives.
    pub io_faults: u64,
    /// Periods in which the plant published its state after the intended time by more than
    /// its lead, a quarter period by default: after the controller's deadline (it could not
    /// keep real time).
    pub overruns: u64,
    /// First step (seq of the state it started from) that ran with the safe input after a
    /// valid input had been applied: when the controller went silent.
    pub first_safe_after_contact: Option<u64>,
    /// Whether the whole horizon was integrated.
    pub completed: bool,
    /// Why the loop ended.
    pub end_reason: String,
    /// Real-time settings that could not be applied.
    pub rt_warnings: Vec<String>,
}

impl PlantReport {
    /// The report of a finished loop.
    pub fn new(
        period: Nanos,
        counters: &PlantCounters,
        overruns: u64,
        first_safe_after_contact: Option<u64>,
        completed: bool,
        end_reason: &str,
        rt_warnings: Vec<String>,
    ) -> Self {
        Self {
            period_ns: period.0,
            steps: counters.steps,
            safe_steps: counters.safe_steps,
            late_inputs: counters.late_inputs,
            aged_inputs: counters.aged_inputs,
            superseded_states: counters.superseded_states,
            rejected: Reject::ALL
                .iter()
                .map(|r| (r.name(), counters.rejected[*r as usize]))
                .collect(),
            controller_sessions: counters.sessions,
            io_faults: counters.io_faults,
            overruns,
            first_safe_after_contact,
            completed,
            end_reason: end_reason.to_owned(),
            rt_warnings,
        }
    }
}
