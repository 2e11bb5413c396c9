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

use super::certificate::{Certificate, FunnelSizing, LevelBounds, SampledCriterion};
use super::gain::{FunnelCounters, FunnelGain};
use super::minimum_phase::{AssumptionError, MinimumPhaseFunnel, check_minimum_phase_with};
use super::non_minimum_phase::{
    ChainDesign, ChainSizingError, NonMinimumPhaseFunnel, NonMinimumPhaseParams,
    SampledCriterionError,
};
use super::schedule::{NewOutputDesign, NewOutputSchedule, ScheduleError};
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

/// A mechanism file's internal coordinate is its free joint j (driven by no motor, held by no
/// loop, so that e_jᵀ [Gᵀ B] = 0): η1 = q_j − springref_j, η2 = e_jᵀ M v. A file without
/// exactly one such joint is refused when the scenario is read, before any law is built.
impl<const N: usize, const L: usize, const M: usize> InternalModel<N>
    for funnelrt_shared::model::tree::TreeModel<N, L, M>
{
    fn internal_coordinates(&self) -> InternalCoordinates<N, 1> {
        let mechanism = self.mechanism();
        let j = mechanism.free_joints()[0];
        let mut select = funnelrt_shared::model::Matrix::<1, N>::zeros();
        select[j] = 1.0;
        InternalCoordinates {
            position: select,
            offset: Vector::<1>::new(mechanism.joints[j].springref),
            momentum: select,
        }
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
    /// The adaptive bias's largest value cancels p somewhere (`docs/funnel-feedback.md` §3b).
    #[error("{file}: [control] law = \"non-minimum-phase\": {source}")]
    Bias {
        /// The scenario file.
        file: String,
        /// What fails.
        source: super::adaptive_bias::BiasTooLarge,
    },
    /// The adaptive bias's range may cancel p or turn it into the c directions, so no funnel
    /// sizing covers it (`docs/funnel-feedback.md` §3b).
    #[error("{file}: [control] law = \"non-minimum-phase\": {source}")]
    BiasRange {
        /// The scenario file.
        file: String,
        /// What fails.
        source: super::bias_range::BiasRangeError,
    },
    /// The sampled top level cannot contract at the scenario's rate (`docs/funnel-feedback.md` §6).
    #[error(
        "{file}: control.rate_hz = {rate_hz}: {source}; raise control.rate_hz or lower \
         control.time_scale / control.gain"
    )]
    RateTooLow {
        /// The scenario file.
        file: String,
        /// The control rate (Hz).
        rate_hz: f64,
        /// The criterion that fails.
        source: SampledCriterionError,
    },
    /// A condition of the level lemma (`docs/funnel-feedback.md` §5a) fails for the scenario.
    #[error("{file}: the a-priori level bounds fail: {levels}")]
    LevelBound {
        /// The scenario file.
        file: String,
        /// The bounds and slacks computed.
        levels: Box<LevelBounds>,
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

    fn first_breach(&self) -> Option<super::FirstBreach> {
        match self {
            Self::MinimumPhase(l) => l.first_breach(),
            Self::NonMinimumPhase(l) => l.first_breach(),
        }
    }

    fn certificate(&self) -> Option<serde_json::Value> {
        match self {
            Self::MinimumPhase(l) => l.certificate(),
            Self::NonMinimumPhase(l) => l.certificate(),
        }
    }

    fn resume(&mut self) {
        match self {
            Self::MinimumPhase(l) => l.resume(),
            Self::NonMinimumPhase(l) => l.resume(),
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

/// The largest real part of the frozen-time eigenvalues of the linearized internal dynamics
/// `zd` of `model` at the table sample `s` (∞ where they cannot be evaluated): what the
/// minimum-phase law's setup checks on every reference state, and its certificate reports.
pub fn frozen_time_eigenvalue<Mo, const N: usize, const L: usize, const M: usize>(
    model: &Mo,
    zd: &ZeroDynamics<'_, Mo, N, L, M, 1>,
    s: &TableSample<N, M, 2>,
) -> f64
where
    Mo: Model<N, L, M> + InternalModel<N>,
{
    let coords = model.internal_coordinates();
    let z = Vector::<2>::new(coords.position_level(&s.q)[0], (coords.position * s.v)[0]);
    zd.jacobians(&[s.y, s.dy, s.ddy], &z, &s.q)
        .map(|(a, _)| {
            let (tr, det) = (a.trace(), a.determinant());
            let disc = 0.25 * tr * tr - det;
            if disc >= 0.0 {
                0.5 * tr + disc.sqrt()
            } else {
                0.5 * tr
            }
        })
        .unwrap_or(f64::INFINITY)
}

/// Builds and checks the scenario's funnel feedback against the nominal `model`, along the
/// reference of the feedforward `table` (its reference state is where the assumptions are
/// checked and, for the non-minimum-phase law, the new output is built), for a law that runs
/// without the feedforward (its certificate counts the feedforward input as demand on the top
/// levels; see [`funnel_feedback_with`]).
pub fn funnel_feedback<Mo, const N: usize, const L: usize, const M: usize>(
    scenario: &Scenario,
    model: &Mo,
    reference: &Reference<M>,
    table: &FeedforwardTable,
) -> Result<FunnelFeedback<Mo, N, L, M>, FeedbackSetupError>
where
    Mo: Model<N, L, M> + InternalModel<N> + Clone,
{
    funnel_feedback_with(scenario, model, reference, table, false)
}

/// [`funnel_feedback`] for a law that runs alone (`with_feedforward = false`) or next to the
/// table's feedforward (`true`): the two differ only in the setup certificate.
pub fn funnel_feedback_with<Mo, const N: usize, const L: usize, const M: usize>(
    scenario: &Scenario,
    model: &Mo,
    reference: &Reference<M>,
    table: &FeedforwardTable,
    with_feedforward: bool,
) -> Result<FunnelFeedback<Mo, N, L, M>, FeedbackSetupError>
where
    Mo: Model<N, L, M> + InternalModel<N> + Clone,
{
    let c = &scenario.control;
    let file = scenario.path.display().to_string();
    let rows = rows::<N, M>(table)?;
    let zd = ZeroDynamics::new(model, model.internal_coordinates());
    match c.law {
        FeedbackLaw::MinimumPhase => {
            let states = rows
                .iter()
                .map(|s| (s.t, s.q, s.v, frozen_time_eigenvalue(model, &zd, s)));
            check_minimum_phase_with(model, states, c.decouple).map_err(|source| {
                FeedbackSetupError::Assumption {
                    file: file.clone(),
                    source,
                }
            })?;
            Ok(FunnelFeedback::MinimumPhase(
                MinimumPhaseFunnel::new(
                    model.clone(),
                    *reference,
                    scenario.funnel,
                    c.gain,
                    FunnelGain::new(c.alpha_max),
                )
                .decoupled(c.decouple),
            ))
        }
        FeedbackLaw::NonMinimumPhase => {
            let setup = RateFreeSetup::from_rows(scenario, &zd, rows, table)?;
            funnel_feedback_on(scenario, model, setup, with_feedforward)
        }
    }
}

/// What the non-minimum-phase law's setup computes before the control rate enters: the
/// reference rows, the new output's schedule along them and the level lemma's bounds
/// (`docs/funnel-feedback.md` §5a). [`funnel_feedback_on`] sizes the chain on it at the
/// scenario's rate; a falsification sweep, which sets the law up at every rate of its grid,
/// computes it once per scenario (`docs/robustness.md` §6, "Throughput").
#[derive(Clone, Debug)]
pub struct RateFreeSetup<const N: usize, const M: usize> {
    rows: Vec<TableSample<N, M, 2>>,
    schedule: NewOutputSchedule<M>,
    levels: LevelBounds,
}

impl<const N: usize, const M: usize> RateFreeSetup<N, M> {
    /// The reference rows, the schedule and the lemma's bounds.
    pub(crate) fn parts(&self) -> (&[TableSample<N, M, 2>], &NewOutputSchedule<M>, &LevelBounds) {
        (&self.rows, &self.schedule, &self.levels)
    }

    /// The rows, schedule and lemma bounds of `scenario`'s non-minimum-phase law for the
    /// nominal `model` along `table`: the errors of [`funnel_feedback_with`] that do not depend
    /// on the rate.
    pub fn new<Mo, const L: usize>(
        scenario: &Scenario,
        model: &Mo,
        table: &FeedforwardTable,
    ) -> Result<Self, FeedbackSetupError>
    where
        Mo: Model<N, L, M> + InternalModel<N>,
    {
        let zd = ZeroDynamics::new(model, model.internal_coordinates());
        Self::from_rows(scenario, &zd, rows::<N, M>(table)?, table)
    }

    fn from_rows<Mo, const L: usize>(
        scenario: &Scenario,
        zd: &ZeroDynamics<'_, Mo, N, L, M, 1>,
        rows: Vec<TableSample<N, M, 2>>,
        table: &FeedforwardTable,
    ) -> Result<Self, FeedbackSetupError>
    where
        Mo: Model<N, L, M>,
    {
        let schedule = NewOutputSchedule::build_designed(
            zd,
            &rows,
            table.sample_period(),
            &NewOutputDesign::of(&scenario.control),
        )
        .map_err(|source| FeedbackSetupError::Schedule {
            file: scenario.path.display().to_string(),
            source,
        })?;
        let levels = ChainDesign::level_bounds(&schedule, scenario)
            .map_err(|e| sizing_error(scenario, e))?;
        Ok(Self {
            rows,
            schedule,
            levels,
        })
    }
}

/// A chain sizing error of `scenario` as the setup reports it (naming the file).
fn sizing_error(scenario: &Scenario, e: ChainSizingError) -> FeedbackSetupError {
    let file = scenario.path.display().to_string();
    match e {
        ChainSizingError::Levels(levels) => FeedbackSetupError::LevelBound { file, levels },
        ChainSizingError::Rate(source) => FeedbackSetupError::RateTooLow {
            file,
            rate_hz: scenario.control.rate_hz,
            source,
        },
        ChainSizingError::Bias(source) => FeedbackSetupError::Bias { file, source },
        ChainSizingError::BiasRange(source) => FeedbackSetupError::BiasRange { file, source },
    }
}

/// The non-minimum-phase law of `scenario` on the rate-free part `setup` (computed for the
/// same scenario apart from `[control].rate_hz`): the chain sized at the scenario's rate, its
/// certificate, the law. [`funnel_feedback_with`] for that law.
pub fn funnel_feedback_on<Mo, const N: usize, const L: usize, const M: usize>(
    scenario: &Scenario,
    model: &Mo,
    setup: RateFreeSetup<N, M>,
    with_feedforward: bool,
) -> Result<FunnelFeedback<Mo, N, L, M>, FeedbackSetupError>
where
    Mo: Model<N, L, M> + InternalModel<N> + Clone,
{
    let RateFreeSetup {
        rows,
        schedule,
        levels,
    } = setup;
    let (levels, design) =
        ChainDesign::sized(&schedule, scenario, levels).map_err(|e| sizing_error(scenario, e))?;
    let certificate = Certificate {
        levels,
        sizing: FunnelSizing::of(&design, &schedule),
        sampled: SampledCriterion::evaluate(
            &design,
            &schedule,
            &scenario.funnel,
            &rows,
            scenario.control.rate_hz,
            with_feedforward,
        ),
    };
    Ok(FunnelFeedback::NonMinimumPhase(Box::new(
        NonMinimumPhaseFunnel::new(NonMinimumPhaseParams {
            model: model.clone(),
            coords: model.internal_coordinates(),
            schedule,
            funnel: scenario.funnel,
            design,
            certificate,
        }),
    )))
}
