//! Funnel feedback laws (`docs/method.md` §5, funnel feedback; derivation and proofs in
//! `docs/funnel-feedback.md`).
//!
//! - [`minimum_phase`]: the relative-degree-2 law on y (A1).
//! - [`schedule`] + [`non_minimum_phase`]: the law on a new output built from the unstable
//!   internal mode, linearized along the feedforward reference (A2, B).
//! - [`gain`]: α(s) = 1/(1 − s) with its defined behaviour at the funnel boundary.
//! - [`WithFeedforward`]: u = u_ff + u_fb from a feedforward law and a feedback law.

pub mod adaptive_bias;
pub mod bias_range;
pub mod certificate;
pub mod coverage;
pub mod decay;
pub mod gain;
pub mod minimum_phase;
pub mod non_minimum_phase;
pub mod replan;
pub mod schedule;
pub mod setup;
pub mod start;
pub mod top_level;

use funnelrt_shared::model::Vector;
use funnelrt_shared::signals::{Command, ControlStatus, Measurement, Tracking};
use funnelrt_shared::time::Nanos;

use crate::ControlLaw;

/// The first control step at which the law measured one of its funnel variables on or outside
/// its funnel (|e_k| ≥ 1): the time and the level (the law's own name for it, e.g. `chi e1`).
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct FirstBreach {
    /// Sample time (s).
    pub t: f64,
    /// The level.
    pub level: &'static str,
    /// |e| of that level there.
    pub value: f64,
}

impl FirstBreach {
    /// The breach at `t` of the level with the largest |e| among `values` (named by `names`).
    pub fn of_levels(t: f64, names: &[&'static str], values: &[f64]) -> Self {
        let (i, value) =
            values
                .iter()
                .copied()
                .enumerate()
                .fold((0, f64::NEG_INFINITY), |best, (i, v)| {
                    if v > best.1 || v.is_nan() {
                        (i, v)
                    } else {
                        best
                    }
                });
        Self {
            t,
            level: names[i],
            value,
        }
    }
}

/// The command of a feedback law: `law` computes u_fb and, if it holds a funnel, the tracking
/// error and radius from a finite measurement (flagging into the status); a non-finite
/// measurement gives u_fb = 0, no tracking and `BAD_MEASUREMENT`. The caller counts the status.
pub(crate) fn feedback_command<const N: usize, const M: usize>(
    meas: &Measurement<N, M>,
    law: impl FnOnce(&mut ControlStatus) -> (Vector<M>, Option<Tracking<M>>),
) -> Command<M> {
    let mut status = ControlStatus::OK;
    // Over the plain slices: nalgebra's chained matrix iterators cost more here than the
    // 12 comparisons themselves (≈ 400 instructions a step on B).
    let finite = [meas.q.as_slice(), meas.v.as_slice(), meas.y.as_slice()]
        .iter()
        .all(|s| s.iter().all(|x| x.is_finite()));
    let (u_fb, tracking) = if finite {
        law(&mut status)
    } else {
        status.insert(ControlStatus::BAD_MEASUREMENT);
        (Vector::<M>::zeros(), None)
    };
    Command {
        u: u_fb,
        u_ff: Vector::<M>::zeros(),
        u_fb,
        status,
        tracking,
    }
}

/// The two-degrees-of-freedom controller `ff+fb`: both laws see the same measurement, the
/// command is the sum, the status the union of both, the tracking error the feedback law's. It adds no parameters or state of its own:
/// the split into an immutable part and a state part (`CONTRIBUTING.md` §1) is the one of the
/// two laws it holds.
#[derive(Clone, Debug)]
pub struct WithFeedforward<F, B> {
    /// The feedforward law (writes u_ff).
    pub feedforward: F,
    /// The feedback law (writes u_fb).
    pub feedback: B,
}

impl<F, B, const N: usize, const M: usize> ControlLaw<N, M> for WithFeedforward<F, B>
where
    F: ControlLaw<N, M>,
    B: ControlLaw<N, M>,
{
    /// # Allocation
    /// None (as the two laws).
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        let mut ff = Command::default();
        let mut fb = Command::default();
        self.feedforward.step(meas, &mut ff);
        self.feedback.step(meas, &mut fb);
        let mut status = ff.status;
        status.insert(fb.status);
        *out = Command {
            u: ff.u + fb.u,
            u_ff: ff.u,
            u_fb: fb.u,
            status,
            tracking: fb.tracking.or(ff.tracking),
        };
    }

    // The gains, first breach, certificate and resume are the feedback law's (the feedforward
    // is a table lookup in time: nothing to restart).
    delegate_law_queries!(feedback);

    /// The feedforward law's open-loop command.
    fn feedforward_at(&mut self, t: Nanos, out: &mut Command<M>) -> bool {
        self.feedforward.feedforward_at(t, out)
    }

    /// The feedback law's integrators stop (the table replay has none).
    fn input_clamped(&mut self, applied: &Command<M>) {
        self.feedback.input_clamped(applied);
    }
}
