//! funnelrt controller: the control laws (feedforward table lookup, funnel feedback, the LQR
//! baseline), the offline feedforward generator and the fixed-rate controller process.
//!
//! Every law implements [`ControlLaw`]: a measurement in, a command out, no transport in sight.
#![deny(missing_docs)]

/// The read-only queries of [`ControlLaw`] (gains, first breach, certificate) answered by the
/// law in field `$inner`, and [`ControlLaw::resume`] passed on to it: for the wrappers that
/// change a law's command, not what it reports or how it restarts its filters.
macro_rules! delegate_law_queries {
    ($inner:ident) => {
        fn gains(&self, out: &mut [f64]) {
            self.$inner.gains(out);
        }

        fn first_breach(&self) -> Option<$crate::funnel::FirstBreach> {
            self.$inner.first_breach()
        }

        fn certificate(&self) -> Option<serde_json::Value> {
            self.$inner.certificate()
        }

        fn resume(&mut self) {
            self.$inner.resume();
        }
    };
}

pub mod choice;
pub mod cli;
pub mod feedforward;
pub mod feedforward_law;
pub mod funnel;
pub mod input_limit;
pub mod internal;
pub mod lqr;
pub mod mismatch;
pub mod process;
pub mod run_table;
pub mod tracked;

use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;

/// A sampled control law for an `N`-coordinate, `M`-input model.
pub trait ControlLaw<const N: usize, const M: usize> {
    /// Computes the command for the hold interval that starts at `meas.t`.
    ///
    /// # Allocation
    /// None: implementations keep their scratch in `self`; no I/O, no clock reads, no panics.
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>);

    /// Writes the funnel gains α of the last step into the first entries of `out`, one per
    /// level of the law's funnel chain (the law's docs say which), for telemetry; entries the
    /// law has no gain for are left as they are. The default reports none.
    ///
    /// # Allocation
    /// None.
    fn gains(&self, out: &mut [f64]) {
        let _ = out;
    }

    /// The first step at which the law measured one of its own funnel variables on or outside
    /// its funnel, if any (read after a run). The default reports none.
    fn first_breach(&self) -> Option<funnel::FirstBreach> {
        None
    }

    /// The law's setup certificate (`docs/funnel-feedback.md`: the a-priori level bounds and the
    /// sampled-data criterion with their slacks), for recordings. The default has none.
    fn certificate(&self) -> Option<serde_json::Value> {
        None
    }

    /// Writes the open-loop command for the hold interval that starts at the simulated time
    /// `t`, the law's feedforward alone with the feedback off, and returns true; a law without
    /// a feedforward writes nothing and returns false (the default). The controller process
    /// commands it while the state is stale, for the stale grace period (`--stale-grace-periods`).
    ///
    /// # Allocation
    /// None.
    fn feedforward_at(&mut self, t: Nanos, out: &mut Command<M>) -> bool {
        let _ = (t, out);
        false
    }

    /// Told before [`Self::step`] on the first state after a gap in the measurements (the state
    /// went stale, a paused plant caught up, the link was down): every state the law integrates
    /// over time (observers, filters, adaptive estimates) starts over from the next measurement
    /// instead of integrating across the gap, and what it learned that does not depend on the
    /// gap (a residual or bias estimate) is kept, so that the resumed command is bumpless
    /// (`docs/faults.md`). The controller process calls it; the default does nothing (a law
    /// that is a function of the measurement and the time alone).
    ///
    /// # Allocation
    /// None.
    fn resume(&mut self) {}

    /// Told after [`Self::step`] that its command was clamped to the actuator limit
    /// ([`input_limit::InputLimited`]; `applied` is the command the plant gets): a law with
    /// integrator states fed by the error undoes their update of this step (anti-windup by
    /// conditional integration, `docs/robustness.md` §2). The default does nothing: the funnel
    /// laws' filters see only measurements, never u.
    ///
    /// # Allocation
    /// None.
    fn input_clamped(&mut self, applied: &Command<M>) {
        let _ = applied;
    }
}

/// The zero input (`--controller none`): the plant runs open loop. It has neither parameters
/// nor state (`CONTRIBUTING.md` §1: nothing to split).
#[derive(Clone, Copy, Debug, Default)]
pub struct ZeroInput;

impl<const N: usize, const M: usize> ControlLaw<N, M> for ZeroInput {
    fn step(&mut self, _meas: &Measurement<N, M>, out: &mut Command<M>) {
        *out = Command::default();
    }
}
