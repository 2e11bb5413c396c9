//! The counters of a controller run: what the loop counts per cycle and the report sums up.
//! Apart from the cycle and the record so that both read them and neither reads the other.

use funnelrt_shared::msg::REJECT_KINDS;

/// Counters of a controller run, reported at the end.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Counters {
    /// Cycles run.
    pub cycles: u64,
    /// Cycles that ran the law on a new state.
    pub law_cycles: u64,
    /// Cycles with a stale state after first contact (open loop or the safe input).
    pub stale_cycles: u64,
    /// Of the stale cycles, those that commanded the feedforward open loop (grace period).
    pub open_loop_cycles: u64,
    /// Cycles before the first state arrived (safe input, not a fault).
    pub waiting_cycles: u64,
    /// Cycles whose input was published after the next deadline, plus deadlines skipped
    /// after waking more than a period late.
    pub deadline_misses: u64,
    /// Rejected states per [`Reject`](funnelrt_shared::msg::Reject) kind (index `Reject as usize`).
    pub rejected: [u64; REJECT_KINDS],
    /// Plant sessions seen (1 normally; more after plant restarts).
    pub sessions: u64,
    /// Valid new states refused because they arrived too late to be of use: their sequence
    /// number lagged the periods since the last accepted state by more than `stale_periods`
    /// (a backlog delivered at once after a network outage; never on one host).
    pub aged_states: u64,
    /// Failed sends or receives.
    pub io_faults: u64,
    /// States after a gap on which the law was resumed ([`ControlLaw::resume`](crate::ControlLaw::resume)): the first
    /// one after a stale episode, or one whose time is more than `stale_periods` periods after
    /// the previous state's of the same plant session (a paused plant that caught up).
    pub resumes: u64,
}

impl Counters {
    /// All rejected states.
    pub fn rejected_total(&self) -> u64 {
        self.rejected.iter().sum()
    }
}
