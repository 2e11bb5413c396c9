//! The sample grid of every run (`simulate`, both real-time processes): samples at
//! t_k = t0 + k·T in integer nanoseconds, T = 1/rate rounded to whole ns.

use crate::scenario::Scenario;
use crate::time::Nanos;

/// The sample grid of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Timing {
    /// First sample time t0.
    pub t0: Nanos,
    /// Control period T.
    pub period: Nanos,
    /// Number of hold intervals; samples are k = 0..=steps.
    pub steps: usize,
}

impl Timing {
    /// The grid of a scenario: T = 1/rate rounded to whole ns, as many periods as fit the
    /// horizon (rounded to the nearest whole number).
    pub fn of(scenario: &Scenario) -> Self {
        let [t0, t1] = scenario.horizon;
        let period = Nanos::from_secs_f64(scenario.control_period());
        let steps = ((t1 - t0) / period.as_secs_f64()).round() as usize;
        Self {
            t0: Nanos::from_secs_f64(t0),
            period,
            steps,
        }
    }

    /// Number of samples recorded (steps + 1: both ends of the horizon).
    pub fn samples(&self) -> usize {
        self.steps + 1
    }
}
