//! Setting the feedback up from a scenario: which law, its startup checks along the
//! feedforward reference, its schedule and gains. Everything that can fail fails here, with the
//! field, time or value that caused it; the step afterwards cannot fail.

use funnelrt_shared::model::car::Car;
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::reference::Reference;
use funnelrt_shared::scenario::{FeedbackLaw, Scenario};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::table::{FeedforwardTable, TableError, TableSample};

use super::gain::{FunnelCounters, FunnelGain};
use super::minimum_phase::{AssumptionError, MinimumPhaseFunnel, check_minimum_phase};
use super::non_minimum_phase::{ChainDesign, NonMinimumPhaseFunnel};
use super::schedule::{NewOutputSchedule, ScheduleError};
use crate::ControlLaw;
use crate::internal::{InternalCoordinates, ZeroDynamics};

/// A model whose internal dynamics have one degree of freedom, with the internal coordinates
/// the feedforward table uses (`crate::internal`).
pub trait InternalModel<const N: usize> {
    /// The coordinates η1 = C q − c, η2 = N M v of this model.
    fn internal_coordinates(&self) -> InternalCoordinates<N, 1>;
}

impl InternalModel<2> for Car {
    fn internal_coordinates(&self) -> InternalCoordinates<2, 1> {
        InternalCoordinates::car(self)
    }
}

impl InternalModel<5> for FiveBar {
    fn internal_coordinates(&self) -> InternalCoordinates<5, 1> {
        InternalCoordinates::fivebar(self)
    }
}

/// Why the feedback could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum FeedbackSetupError {
    /// The feedforward table does not fit the model.
    #[error(transparent)]
    Table(#[from] TableError),
    /// The minimum-phase law's assumptions fail along the reference.
    #[error("{file}: [control] law = \"minimum-phase\": {source}")]
    Assumption {
        /// The scenario file.
        file: String,
        /// What fails.
        source: AssumptionError,
    },
    /// The non-minimum-phase law's new output cannot be built along the reference.
    #[error("{file}: [control] law = \"non-minimum-phase\": {source}")]
    Schedule {
        /// The scenario file.
        file: String,
        /// What fails.
        source: ScheduleError,
    },
    /// The per-sample gain limit T ω k α ≤ 2 leaves α no room (cap below 1.25).
    #[error(
        "{file}: control.rate_hz = {rate_hz}: the sampled funnel law needs T * time_scale * gain <= 1.6 \
         (here {product:.3}: the per-sample cap 2/(T w k) of alpha would be below 1.25); raise \
         control.rate_hz or lower control.time_scale / control.gain"
    )]
    RateTooLow {
        /// The scenario file.
        file: String,
        /// The control rate (Hz).
        rate_hz: f64,
        /// T ω k.
        product: f64,
    },
}

/// The funnel feedback of a scenario: one of the two laws, chosen by `[control] law`.
#[derive(Clone, Debug)]
pub enum FunnelFeedback<Mo, const N: usize, const L: usize, const M: usize> {
    /// The relative-degree-2 law on y.
    MinimumPhase(MinimumPhaseFunnel<Mo, N, L, M>),
    /// The law on the new output.
    NonMinimumPhase(Box<NonMinimumPhaseFunnel<Mo, N, L, M>>),
}

impl<Mo, const N: usize, const L: usize, const M: usize> FunnelFeedback<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// How often the boundary behaviour was used so far.
    pub fn counters(&self) -> FunnelCounters {
        match self {
            Self::MinimumPhase(l) => l.counters(),
            Self::NonMinimumPhase(l) => l.counters(),
        }
    }
}

impl<Mo, const N: usize, const L: usize, const M: usize> ControlLaw<N, M>
    for FunnelFeedback<Mo, N, L, M>
where
    Mo: Model<N, L, M>,
{
    /// # Allocation
    /// None.
    fn step(&mut self, meas: &Measurement<N, M>, out: &mut Command<M>) {
        match self {
            Self::MinimumPhase(l) => l.step(meas, out),
            Self::NonMinimumPhase(l) => l.step(meas, out),
        }
    }

    fn gains(&self, out: &mut [f64]) {
        match self {
            Self::MinimumPhase(l) => l.gains(out),
            Self::NonMinimumPhase(l) => l.gains(out),
        }
    }
}

/// The rows of a table in typed form (setup only).
fn rows<const N: usize, const M: usize>(
    table: &FeedforwardTable,
) -> Result<Vec<TableSample<N, M, 2>>, TableError> {
    table.check_dimensions::<N, M, 2>()?;
    Ok((0..table.len())
        .map(|i| table.sample::<N, M, 2>(i))
        .collect())
}

/// Builds and checks the scenario's funnel feedback against the nominal `model`, along the
/// reference of the feedforward `table` (its reference state is where the assumptions are
/// checked and, for the non-minimum-phase law, the new output is built).
pub fn funnel_feedback<Mo, const N: usize, const L: usize, const M: usize>(
    scenario: &Scenario,
    model: &Mo,
    reference: &Reference<M>,
    table: &FeedforwardTable,
) -> Result<FunnelFeedback<Mo, N, L, M>, FeedbackSetupError>
where
    Mo: Model<N, L, M> + InternalModel<N> + Clone,
{
    let c = &scenario.control;
    let file = scenario.path.display().to_string();
    let rows = rows::<N, M>(table)?;
    let zd = ZeroDynamics::new(model, model.internal_coordinates());
    let period = scenario.control_period();
    match c.law {
        FeedbackLaw::MinimumPhase => {
            let coords = model.internal_coordinates();
            let states = rows.iter().map(|s| {
                let z =
                    Vector::<2>::new(coords.position_level(&s.q)[0], (coords.position * s.v)[0]);
                let eig = zd
                    .jacobians(&[s.y, s.dy, s.ddy], &z, &s.q)
                    .map(|(a, _)| {
                        let (tr, det) = (a.trace(), a.determinant());
                        let disc = 0.25 * tr * tr - det;
                        if disc >= 0.0 {
                            0.5 * tr + disc.sqrt()
                        } else {
                            0.5 * tr
                        }
                    })
                    .unwrap_or(f64::INFINITY);
                (s.t, s.q, s.v, eig)
            });
            check_minimum_phase(model, states).map_err(|source| {
                FeedbackSetupError::Assumption {
                    file: file.clone(),
                    source,
                }
            })?;
            Ok(FunnelFeedback::MinimumPhase(MinimumPhaseFunnel::new(
                model.clone(),
                *reference,
                scenario.funnel,
                c.gain,
                FunnelGain::new(c.alpha_max),
            )))
        }
        FeedbackLaw::NonMinimumPhase => {
            let product = period * c.time_scale * c.gain;
            if product > 1.6 {
                return Err(FeedbackSetupError::RateTooLow {
                    file,
                    rate_hz: c.rate_hz,
                    product,
                });
            }
            let schedule =
                NewOutputSchedule::build(&zd, &rows, table.sample_period()).map_err(|source| {
                    FeedbackSetupError::Schedule {
                        file: file.clone(),
                        source,
                    }
                })?;
            let design = ChainDesign::new(&schedule, c, period);
            Ok(FunnelFeedback::NonMinimumPhase(Box::new(
                NonMinimumPhaseFunnel::new(
                    model.clone(),
                    model.internal_coordinates(),
                    schedule,
                    scenario.funnel,
                    design,
                ),
            )))
        }
    }
}
