//! The checked inbox of a channel: receive the newest message, validate it, order it by
//! session and sequence number, count rejects by reason.

use crate::msg::{
    ControlInput, ControllerTelemetry, REJECT_KINDS, Reject, SeqGuard, SeqVerdict, StateMsg,
};
use crate::services::{self, ChannelPayload, Latest};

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
