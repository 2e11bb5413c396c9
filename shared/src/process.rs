//! The runtime kit both real-time processes (controller and plant) use: their common
//! configuration, their setup error, the node they open their ports on, the real-time
//! preparation, and the checked inbox (receive the newest message, validate it, order it by
//! session and sequence number, count rejects by reason).

use std::path::PathBuf;

use crate::msg::{
    ControlInput, ControllerTelemetry, REJECT_KINDS, Reject, SeqGuard, SeqVerdict, StateMsg,
};
use crate::realtime::{self, WaitMode};
use crate::recording::RecordingError;
use crate::services::{self, ChannelPayload, Latest, SetupError};
use crate::time::Nanos;

/// How one process runs, as far as both processes agree (from [`crate::process_args`]).
#[derive(Clone, Debug, PartialEq)]
pub struct RuntimeConfig {
    /// Service prefix shared by the controller and the plant.
    pub prefix: String,
    /// How to wait for each deadline.
    pub wait: WaitMode,
    /// How long a hybrid wait spins before each deadline; None: the default of the period,
    /// [`realtime::hybrid_spin`].
    pub hybrid_spin: Option<Nanos>,
    /// Core to pin to (None: not pinned).
    pub core: Option<usize>,
    /// Ask for SCHED_FIFO (and mlockall) at this priority; None: stay SCHED_OTHER.
    pub fifo_priority: Option<i32>,
    /// Directory for the process's CSV log and JSON report (None: no files).
    pub out_dir: Option<PathBuf>,
}

impl RuntimeConfig {
    /// How long a hybrid wait of a loop with `period` spins before each deadline: the tuned
    /// value, or [`realtime::hybrid_spin`] of the period.
    pub fn spin(&self, period: Nanos) -> Nanos {
        self.hybrid_spin
            .unwrap_or_else(|| realtime::hybrid_spin(period))
    }

    /// Pins, raises and locks the calling process as configured (before its loop); prints
    /// each warning (what could not be applied) on stderr prefixed by `process`, and returns
    /// them for the report.
    pub fn prepare(&self, process: &str) -> Vec<String> {
        let warnings = realtime::prepare(self.core, self.fifo_priority, self.wait);
        for w in &warnings {
            eprintln!("{process}: warning: {w}");
        }
        warnings
    }
}

/// Why a real-time process could not run.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// A port could not be opened.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The real-time preparation failed (the termination handler could not be installed).
    #[error(transparent)]
    Realtime(#[from] realtime::RealtimeError),
    /// A log file could not be written.
    #[error(transparent)]
    Output(RecordingError),
}

/// A new node named `node_name`, after removing what dead nodes left behind.
pub fn open_node(node_name: &str) -> Result<iceoryx2::node::Node<services::Ipc>, SetupError> {
    services::cleanup_dead_nodes();
    services::create_node(node_name)
}

/// A message the checked inbox can order: it names its sender's session and its sequence
/// number.
pub trait Sequenced: ChannelPayload {
    /// Random id of the sending process run.
    fn session(&self) -> u64;
    /// Sequence number within the session.
    fn seq(&self) -> u64;
}

impl Sequenced for StateMsg {
    fn session(&self) -> u64 {
        self.session
    }
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl Sequenced for ControllerTelemetry {
    fn session(&self) -> u64 {
        self.session
    }
    fn seq(&self) -> u64 {
        self.seq
    }
}

impl Sequenced for ControlInput {
    fn session(&self) -> u64 {
        self.session
    }
    fn seq(&self) -> u64 {
        self.seq
    }
}

/// What one look into the inbox found.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Received<T> {
    /// Nothing new: no message yet, the one accepted last again, or a receive that failed
    /// (counted in [`Inbox::io_faults`]).
    Nothing,
    /// The newest message was rejected (counted in [`Inbox::rejected`]).
    Rejected(Reject),
    /// A valid message newer than the last accepted one of the same session.
    Newer(T),
    /// A valid message of a new session (first contact or a restarted peer).
    NewSession(T),
}

/// Receives per [`Inbox::receive`]: two per publisher the channel admits, so that every
/// publisher's newest sample is read even when one of them sends again during the drain.
pub const DRAIN_LIMIT: usize = 2 * services::settings::MAX_PUBLISHERS;

/// The checked inbox of one channel: the port, the sequence guard and the counts of what was
/// refused.
pub struct Inbox<T: Sequenced> {
    rx: Latest<T>,
    guard: SeqGuard,
    rejected: [u64; REJECT_KINDS],
    io_faults: u64,
}

impl<T: Sequenced> Inbox<T> {
    /// The inbox of an open port.
    pub fn new(rx: Latest<T>) -> Self {
        Self {
            rx,
            guard: SeqGuard::default(),
            rejected: [0; REJECT_KINDS],
            io_faults: 0,
        }
    }

    /// Drains the channel (every publisher's newest sample, at most [`DRAIN_LIMIT`] receives),
    /// validates each sample with `check` (schema, dimensions, finite, bounds) and orders it by
    /// session and sequence number; returns the newest valid sample of the current session,
    /// else the newest valid one of another session (first contact, a restarted peer), else
    /// what was wrong. A refused sample is counted by its reason and never returned.
    ///
    /// Draining is what keeps a second publisher from starving the receiver: iceoryx2 keeps
    /// one sample per publisher (buffer 1, safe overflow) and a receive returns the first
    /// publisher's, so one receive per cycle would return a flooder's sample every cycle and
    /// never the peer's (issue 27). A valid sample of another session is taken only when the
    /// current session sent nothing new (`docs/protocol.md`).
    ///
    /// # Allocation
    /// None.
    pub fn receive(&mut self, check: impl Fn(&T) -> Result<(), Reject>) -> Received<T> {
        let mut current: Option<T> = None;
        let mut other: Option<T> = None;
        let mut refused = None;
        for _ in 0..DRAIN_LIMIT {
            let msg = match self.rx.newest() {
                Ok(Some(msg)) => msg,
                Ok(None) => break,
                Err(_) => {
                    self.io_faults += 1;
                    break;
                }
            };
            if let Err(reject) = check(&msg) {
                self.rejected[reject as usize] += 1;
                refused = Some(reject);
                continue;
            }
            match self.guard.classify(msg.session(), msg.seq()) {
                SeqVerdict::Newer => {
                    if current.is_none_or(|c| msg.seq() > c.seq()) {
                        current = Some(msg);
                    }
                }
                SeqVerdict::NewSession => other = Some(msg),
                SeqVerdict::Same => {}
                SeqVerdict::Backwards => {
                    self.rejected[Reject::SeqBackwards as usize] += 1;
                    refused = Some(Reject::SeqBackwards);
                }
            }
        }
        if let Some(msg) = current {
            self.guard.accept(msg.session(), msg.seq());
            Received::Newer(msg)
        } else if let Some(msg) = other {
            self.guard.accept(msg.session(), msg.seq());
            Received::NewSession(msg)
        } else {
            refused.map_or(Received::Nothing, Received::Rejected)
        }
    }

    /// Rejected messages per [`Reject`] kind (index `Reject as usize`).
    pub fn rejected(&self) -> [u64; REJECT_KINDS] {
        self.rejected
    }

    /// Failed receives.
    pub fn io_faults(&self) -> u64 {
        self.io_faults
    }
}
