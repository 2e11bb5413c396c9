//! The tracking error of a law that holds no funnel of its own (`none`, `ff`, `ff+lqr`): the
//! measured output against the scenario's reference, and the scenario's funnel radius, so that
//! every command carries its [`Tracking`] and nothing downstream (telemetry, monitor, the
//! controller's log) recomputes it. The funnel laws compute theirs in their own step.

use funnelrt_shared::funnel::ExponentialFunnel;
use funnelrt_shared::reference::Reference;
use funnelrt_shared::signals::{Command, Measurement, Tracking};
use funnelrt_shared::time::Nanos;

use crate::ControlLaw;

/// A law without a funnel, with the reference and funnel its commands are judged against. The
/// reference and funnel are immutable parameters; the law keeps its own split.
#[derive(Clone, Debug)]
pub struct Tracked<L, const M: usize> {
    /// The law.
    pub law: L,
    /// The scenario's reference y_ref(t).
    pub reference: Reference<M>,
    /// The scenario's funnel.
    pub funnel: ExponentialFunnel,
}

impl<L, const N: usize, const M: usize> ControlLaw<N, M> for Tracked<L, M>
where
    L: ControlLaw<N, M>,
{
    /// The law's command with e = y − y_ref(t) and 1/ϕ(t) at the measurement's time.
    ///
    /// # Allocation
    /// None.
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        self.law.step(meas, out);
        let t = meas.t.as_secs_f64();
        out.tracking = Some(Tracking {
            e: meas.y - self.reference.evaluate(t)[0],
            funnel: self.funnel.radius(t),
        });
    }

    delegate_law_queries!(law);

    fn feedforward_at(&mut self, t: Nanos, out: &mut Command<M>) -> bool {
        self.law.feedforward_at(t, out)
    }

    fn input_clamped(&mut self, applied: &Command<M>) {
        self.law.input_clamped(applied);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ZeroInput;
    use funnelrt_shared::model::Vector;
    use funnelrt_shared::scenario::Scenario;

    /// The error is the measured output against the reference at the measurement's time, the
    /// radius the funnel's there: checked against the reference and funnel evaluated directly.
    #[test]
    fn tracking_is_the_measured_output_against_the_reference() {
        let scenario = Scenario::load(std::path::Path::new(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../scenarios/a1.toml"
        )))
        .expect("scenario a1");
        let reference = scenario.reference(Vector::<1>::zeros());
        let mut law = Tracked {
            law: ZeroInput,
            reference,
            funnel: scenario.funnel,
        };
        let meas = Measurement::<2, 1> {
            t: Nanos::from_secs_f64(1.25),
            y: Vector::<1>::new(0.3),
            ..Measurement::default()
        };
        let mut out = Command::default();
        law.step(&meas, &mut out);
        let tracking = out.tracking.expect("a tracked law always reports");
        let want = 0.3 - reference.evaluate(1.25)[0][0];
        assert_eq!(tracking.e[0], want);
        assert_eq!(tracking.funnel, scenario.funnel.radius(1.25));
        assert!(want != 0.3, "the reference must not be zero at t = 1.25 s");
        assert_eq!(out.u, Vector::<1>::zeros());
    }
}
