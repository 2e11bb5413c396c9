//! The sample grid of every run (`simulate`, both real-time processes): samples at
//! t_k = t0 + k·T in integer nanoseconds, T = 1/rate rounded to whole ns.

use funnelrt_model::time::Nanos;

/// What a run's sample grid is made of: the horizon and the control period, in seconds (a
/// scenario, implemented by the scenario reader, which sits above this floor).
pub trait GridSource {
    /// The horizon [t0, t1] in seconds.
    fn horizon_s(&self) -> [f64; 2];
    /// The control period T in seconds (1/rate).
    fn control_period_s(&self) -> f64;
}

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
    pub fn of(scenario: &(impl GridSource + ?Sized)) -> Self {
        let [t0, t1] = scenario.horizon_s();
        let period = Nanos::from_secs_f64(scenario.control_period_s());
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
