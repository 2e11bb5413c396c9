//! The typed signals between plant and controller, independent of any transport: what the
//! plant's sensors report and what the controller commands. IPC messages convert to and from
//! these at the edge, so the same control law runs in-process, across processes and in tests.

use crate::model::Vector;
use crate::time::Nanos;

/// What the controller measures at one sample: `docs/benchmark-systems.md` names q, v and the
/// output y (the five-bar has a tip sensor; the car's y is h(q)). Possibly noisy.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Measurement<const N: usize, const M: usize> {
    /// Sample time stamp, on the plant's clock.
    pub t: Nanos,
    /// Measured generalized coordinates (rad or m).
    pub q: Vector<N>,
    /// Measured generalized velocities (rad/s or m/s).
    pub v: Vector<N>,
    /// Measured output (m).
    pub y: Vector<M>,
}

impl<const N: usize, const M: usize> Default for Measurement<N, M> {
    fn default() -> Self {
        Self {
            t: Nanos::ZERO,
            q: Vector::zeros(),
            v: Vector::zeros(),
            y: Vector::zeros(),
        }
    }
}

/// Status bits of a controller step: a status is data, never a panic.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash)]
pub struct ControlStatus(pub u32);

impl ControlStatus {
    /// Nothing to report.
    pub const OK: Self = Self(0);
    /// The measured error was on or outside the funnel boundary (ϕ‖e‖ ≥ 1).
    pub const FUNNEL_BREACH: Self = Self(1);
    /// A feedback law could not use the measurement: it held a non-finite number (the law's
    /// feedback u_fb is then 0, so the command is the feedforward alone, if the controller has
    /// one: not the safe input), or the non-minimum-phase law could not evaluate the nominal
    /// dynamics at the measured state (its acceleration estimate falls back to the zero-input
    /// accelerations or zero). The controller process rejects a non-finite state before the law
    /// sees it (`Reject::NonFinite`); only a state that then stays missing gets the safe input
    /// ([`Self::STALE_MEASUREMENT`]).
    pub const BAD_MEASUREMENT: Self = Self(1 << 1);
    /// The feedforward table had no sample for this time (before its start or after its end).
    pub const OUTSIDE_TABLE: Self = Self(1 << 2);
    /// The measurement was stale (plant late or dead); the safe input was commanded.
    pub const STALE_MEASUREMENT: Self = Self(1 << 3);
    /// The funnel gain reached its saturation limit.
    pub const GAIN_SATURATED: Self = Self(1 << 4);
    /// The measurement was stale and, within the stale grace period, the law's feedforward at
    /// the predicted time was commanded open loop (feedback off) instead of the safe input;
    /// set together with [`Self::STALE_MEASUREMENT`].
    pub const OPEN_LOOP: Self = Self(1 << 5);
    /// The law's command exceeded the actuator limit it was told (`[plant] input_limit` with
    /// `[control] knows_input_limit`) and was clamped to it (`docs/robustness.md` §2).
    pub const INPUT_SATURATED: Self = Self(1 << 6);

    /// True when every bit of `other` is set.
    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Sets the bits of `other`.
    pub fn insert(&mut self, other: Self) {
        self.0 |= other.0;
    }
}

/// The tracking error a law measured and the funnel radius it holds that error to, both at the
/// measurement's time: computed once, by the law, and carried with its command to the
/// telemetry, the monitor and the controller's log (`docs/protocol.md`, telemetry).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Tracking<const M: usize> {
    /// e = y − y_ref as the law measured it (m): the funnel laws report the error their
    /// funnel acts on (the non-minimum-phase law: the filtered tip sensor against its
    /// reference output), the others the measured output against the reference.
    pub e: Vector<M>,
    /// Funnel radius 1/ϕ(t), the ‖e‖ allowed at the measurement's time (m).
    pub funnel: f64,
}

/// What the controller commands for one hold interval, split into its parts for the recording.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Command<const M: usize> {
    /// Total input u = u_ff + u_fb (N or N·m), held until the next sample.
    pub u: Vector<M>,
    /// Feedforward part.
    pub u_ff: Vector<M>,
    /// Feedback part.
    pub u_fb: Vector<M>,
    /// Status bits of the step that produced it.
    pub status: ControlStatus,
    /// The error and funnel radius of the measurement the command answers; `None` when no
    /// law evaluated one (the safe input, a non-finite measurement, the plant's copy of an
    /// input, which carries only u).
    pub tracking: Option<Tracking<M>>,
}

impl<const M: usize> Default for Command<M> {
    fn default() -> Self {
        Self {
            u: Vector::zeros(),
            u_ff: Vector::zeros(),
            u_fb: Vector::zeros(),
            status: ControlStatus::OK,
            tracking: None,
        }
    }
}
