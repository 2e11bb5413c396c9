//! The feedforward control law: replays the table's u_ff under a zero-order hold.
//!
//! A hold keeps u constant on [t_k, t_k + T). The held value that best represents a smooth
//! u_ff(t) over the interval is its mean, u_ff(t_k + T/2) + O(T²); reading the table at t_k
//! instead delays the input by T/2 (`docs/benchmark-systems.md`: ≈ 8e-5 m of tip error on
//! B-nominal).
//! [`LookupPoint::Middle`] (the default) reads at t_k + T/2; with the default table period
//! T/2 that time is a table row and the lookup is exact.

use std::sync::Arc;

use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::table::{FeedforwardTable, Interpolation, TableError};
use funnelrt_shared::time::Nanos;

use crate::ControlLaw;

/// Where in the hold interval [t_k, t_k + T) the table is read.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum LookupPoint {
    /// At t_k: the hold then delays u_ff by T/2.
    Start,
    /// At t_k + T/2: compensates the hold's half-sample delay.
    #[default]
    Middle,
}

impl LookupPoint {
    /// Offset from t_k of the lookup time for a hold period `period` (s).
    pub fn offset(self, period: f64) -> f64 {
        match self {
            Self::Start => 0.0,
            Self::Middle => 0.5 * period,
        }
    }
}

/// `--controller ff`: u = u_ff from the table, no feedback.
///
/// Parameters only (`CONTRIBUTING.md` §1): the law has no state, so its lookup
/// ([`Self::command_at`]) borrows it immutably.
#[derive(Clone, Debug)]
pub struct FeedforwardLaw<const M: usize> {
    table: Arc<FeedforwardTable>,
    offset: f64,
    interpolation: Interpolation,
}

impl<const M: usize> FeedforwardLaw<M> {
    /// The law for hold period `period` (s), reading at `point` with `interpolation`. Fails if
    /// the table does not have M inputs.
    pub fn new(
        table: Arc<FeedforwardTable>,
        period: f64,
        point: LookupPoint,
        interpolation: Interpolation,
    ) -> Result<Self, TableError> {
        let l = table.layout();
        if l.m != M {
            return Err(TableError::Dimensions {
                m: l.m,
                n: l.n,
                e: l.e,
                want_m: M,
                want_n: l.n,
                want_e: l.e,
            });
        }
        Ok(Self {
            table,
            offset: point.offset(period),
            interpolation,
        })
    }

    /// The command for the hold interval that starts at the simulated time `t`: u = u_ff read
    /// at t + offset, u_fb = 0, the table's status.
    ///
    /// # Allocation
    /// None: one stencil and M weighted sums.
    pub fn command_at(&self, t: Nanos, out: &mut Command<M>) {
        let t = t.as_secs_f64() + self.offset;
        let status = self.table.u_ff_at(t, self.interpolation, &mut out.u_ff);
        out.u_fb.fill(0.0);
        out.u = out.u_ff;
        // Finite: tables are checked for non-finite numbers when built or read.
        out.status = status;
        // Replayed, not measured: no tracking error of its own (`Tracked` adds it in a run).
        out.tracking = None;
    }
}

impl<const N: usize, const M: usize> ControlLaw<N, M> for FeedforwardLaw<M> {
    /// # Allocation
    /// None (see [`FeedforwardLaw::command_at`]).
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        self.command_at(meas.t, out);
    }

    /// # Allocation
    /// None, as [`ControlLaw::step`].
    fn feedforward_at(&mut self, t: Nanos, out: &mut Command<M>) -> bool {
        self.command_at(t, out);
        true
    }
}
