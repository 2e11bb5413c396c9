//! The `--controller` choice and the one place that turns it into a control law.
//!
//! To add a controller: add its arm to [`control_law`] (it gets the scenario, the nominal model
//! and the reference, and returns a boxed [`ControlLaw`]). `simulate`, the controller process,
//! the recording and the command lines need no change.

use std::sync::Arc;

use crate::feedforward_law::FeedforwardLaw;
use crate::funnel::WithFeedforward;
use crate::funnel::setup::{
    FeedbackSetupError, InternalModel, RateFreeSetup, funnel_feedback_on, funnel_feedback_with,
};
use crate::input_limit::InputLimited;
use crate::lqr::{LqrFeedback, LqrParams, LqrSetupError};
use crate::tracked::Tracked;
use crate::{ControlLaw, ZeroInput};
use funnelrt_shared::model::Model;
use funnelrt_shared::reference::Reference;
use funnelrt_shared::scenario::{FeedbackLaw, Scenario};
use funnelrt_shared::table::{FeedforwardTable, TableError};

use crate::run_table::FeedforwardOptions;

/// Which controller drives the plant (`--controller`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, clap::ValueEnum)]
pub enum ControllerChoice {
    /// Zero input: the plant runs open loop.
    None,
    /// Feedforward alone (servo-constraint table).
    #[value(name = "ff")]
    Ff,
    /// Funnel feedback alone.
    #[value(name = "fb")]
    Fb,
    /// Feedforward plus funnel feedback.
    #[value(name = "ff+fb")]
    FfFb,
    /// Feedforward plus a time-varying LQR on the state error (the baseline, `docs/lqr.md`).
    #[value(name = "ff+lqr")]
    FfLqr,
}

impl ControllerChoice {
    /// The name as written on the command line and in recordings.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Ff => "ff",
            Self::Fb => "fb",
            Self::FfFb => "ff+fb",
            Self::FfLqr => "ff+lqr",
        }
    }
}

impl std::fmt::Display for ControllerChoice {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// Why a controller could not be set up.
#[derive(Debug, thiserror::Error)]
pub enum ControllerError {
    /// The controller needs the feedforward table and the run has none.
    #[error("controller `{0}` needs the feedforward table, and none was set up")]
    NoFeedforward(ControllerChoice),
    /// The feedforward table does not fit the model.
    #[error(transparent)]
    Table(#[from] TableError),
    /// The funnel feedback could not be set up (its assumptions fail along the reference).
    #[error(transparent)]
    Feedback(#[from] FeedbackSetupError),
    /// The LQR could not be set up.
    #[error(transparent)]
    Lqr(#[from] LqrSetupError),
}

impl ControllerChoice {
    /// True when the controller needs the feedforward table: the feedforward replays it, the
    /// funnel feedback is checked and built along its reference state.
    pub fn needs_table(self) -> bool {
        !matches!(self, Self::None)
    }
}

/// The table-replaying feedforward law of a run.
fn feedforward_law<const M: usize>(
    choice: ControllerChoice,
    scenario: &Scenario,
    feedforward: Option<&Arc<FeedforwardTable>>,
    ff_options: &FeedforwardOptions,
) -> Result<FeedforwardLaw<M>, ControllerError> {
    let table = feedforward.ok_or(ControllerError::NoFeedforward(choice))?;
    Ok(FeedforwardLaw::<M>::new(
        Arc::clone(table),
        scenario.control_period(),
        ff_options.lookup,
        ff_options.interpolation,
    )?)
}

/// A law without a funnel of its own, with the scenario's reference and funnel its tracking
/// error is reported against (the funnel laws compute theirs in their step).
fn tracked<L, const M: usize>(
    law: L,
    scenario: &Scenario,
    reference: &Reference<M>,
) -> Tracked<L, M> {
    Tracked {
        law,
        reference: *reference,
        funnel: scenario.funnel,
    }
}

/// A control law set up once and instantiated fresh for each run: `funnelrt sweep` sets every
/// controller up once for the nominal model and gives each draw its own copy, in the state the
/// setup left it (no step taken). Shared by reference across the sweep's threads.
pub trait LawPrototype<const N: usize, const M: usize>: Send + Sync {
    /// A fresh law (a copy of the set-up one).
    fn instance(&self) -> Box<dyn ControlLaw<N, M>>;
}

impl<T, const N: usize, const M: usize> LawPrototype<N, M> for T
where
    T: ControlLaw<N, M> + Clone + Send + Sync + 'static,
{
    fn instance(&self) -> Box<dyn ControlLaw<N, M>> {
        Box::new(self.clone())
    }
}

/// The control law for `choice` on `scenario`, built against the controller's NOMINAL `model`
/// (never the plant's), the scenario's reference and, when the run has one, the feedforward
/// table (`ff_options` says how it is read). With `[plant] input_limit` and
/// `[control] knows_input_limit` the law is told the limit ([`InputLimited`]).
pub fn control_law<Mo, const N: usize, const L: usize, const M: usize>(
    choice: ControllerChoice,
    scenario: &Scenario,
    model: &Mo,
    reference: &Reference<M>,
    feedforward: Option<&Arc<FeedforwardTable>>,
    ff_options: &FeedforwardOptions,
) -> Result<Box<dyn ControlLaw<N, M>>, ControllerError>
where
    Mo: Model<N, L, M> + InternalModel<N> + Clone + Send + Sync + 'static,
{
    Ok(law_prototype(
        choice,
        scenario,
        model,
        reference,
        feedforward,
        ff_options,
        None,
    )?
    .instance())
}

/// [`control_law`] as a prototype to copy from (the setup runs once, here), with the
/// rate-free part of a non-minimum-phase funnel law's setup `rate_free` where it was computed
/// beforehand for the same scenario apart from its rate (a sweep over rates computes it once);
/// `None` computes it here. Laws other than fb and ff+fb with the non-minimum-phase law ignore
/// it.
pub fn law_prototype<Mo, const N: usize, const L: usize, const M: usize>(
    choice: ControllerChoice,
    scenario: &Scenario,
    model: &Mo,
    reference: &Reference<M>,
    feedforward: Option<&Arc<FeedforwardTable>>,
    ff_options: &FeedforwardOptions,
    rate_free: Option<&RateFreeSetup<N, M>>,
) -> Result<Box<dyn LawPrototype<N, M>>, ControllerError>
where
    Mo: Model<N, L, M> + InternalModel<N> + Clone + Send + Sync + 'static,
{
    let feedback = |table: &FeedforwardTable, with_feedforward: bool| match rate_free {
        Some(setup) if scenario.control.law == FeedbackLaw::NonMinimumPhase => {
            funnel_feedback_on(scenario, model, setup.clone(), with_feedforward)
        }
        _ => funnel_feedback_with(scenario, model, reference, table, with_feedforward),
    };
    let law: Box<dyn LawPrototype<N, M>> = match choice {
        ControllerChoice::None => Box::new(tracked(ZeroInput, scenario, reference)),
        ControllerChoice::Ff => Box::new(tracked(
            feedforward_law::<M>(choice, scenario, feedforward, ff_options)?,
            scenario,
            reference,
        )),
        ControllerChoice::Fb => {
            let table = feedforward.ok_or(ControllerError::NoFeedforward(choice))?;
            Box::new(feedback(table, false)?)
        }
        ControllerChoice::FfFb => {
            let table = feedforward.ok_or(ControllerError::NoFeedforward(choice))?;
            Box::new(WithFeedforward {
                feedforward: feedforward_law::<M>(choice, scenario, feedforward, ff_options)?,
                feedback: feedback(table, true)?,
            })
        }
        ControllerChoice::FfLqr => {
            let table = feedforward.ok_or(ControllerError::NoFeedforward(choice))?;
            let period = scenario.control_period();
            let params = LqrParams::new(
                model,
                Arc::clone(table),
                period,
                ff_options.lookup.offset(period),
                ff_options.interpolation,
                &scenario.control.lqr,
            )?;
            let law = WithFeedforward {
                feedforward: feedforward_law::<M>(choice, scenario, feedforward, ff_options)?,
                feedback: LqrFeedback::new(Arc::new(params)),
            };
            Box::new(tracked(law, scenario, reference))
        }
    };
    Ok(match scenario.plant.input_limit {
        Some(limit) if scenario.control.knows_input_limit && choice != ControllerChoice::None => {
            Box::new(InputLimitedPrototype { law, limit })
        }
        _ => law,
    })
}

/// The prototype of a law told the input limit: each instance is [`InputLimited`] around a
/// fresh instance of the law.
struct InputLimitedPrototype<const N: usize, const M: usize> {
    law: Box<dyn LawPrototype<N, M>>,
    limit: f64,
}

impl<const N: usize, const M: usize> LawPrototype<N, M> for InputLimitedPrototype<N, M> {
    fn instance(&self) -> Box<dyn ControlLaw<N, M>> {
        Box::new(InputLimited {
            law: self.law.instance(),
            limit: self.limit,
        })
    }
}
