//! The counters of a plant run: what the loop counts per period and the report sums up.
//! Apart from the step and the record so that both read them and neither reads the other.

use funnelrt_shared::msg::REJECT_KINDS;

/// Counters of a plant run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PlantCounters {
    /// Steps integrated.
    pub steps: u64,
    /// Steps that ran with the safe input (no valid input yet, or stale).
    pub safe_steps: u64,
    /// Steps whose input did not answer the state published just before (held from earlier).
    pub late_inputs: u64,
    /// Steps on the safe input because the newest input, though it arrived within the
    /// timeout, answered a state older than the timeout (see [`PlantLoopModel::input_timeout`](super::PlantLoopModel::input_timeout)).
    pub aged_inputs: u64,
    /// States not published because the plant was more than its input timeout behind its grid
    /// (catching up after a pause): history by the time they would arrive, superseded by the
    /// states of the periods it is back on time for.
    pub superseded_states: u64,
    /// Rejected inputs per [`Reject`](funnelrt_shared::msg::Reject) kind.
    pub rejected: [u64; REJECT_KINDS],
    /// Controller sessions seen.
    pub sessions: u64,
    /// Failed sends or receives.
    pub io_faults: u64,
}
