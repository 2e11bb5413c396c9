//! The `--controller` choice and the one place that turns it into a control law.
//!
//! To add a controller: add its arm to [`control_law`] (it gets the scenario, the nominal model
//! and the reference, and returns a boxed [`ControlLaw`]). The runner, the recording and the CLI
//! need no change.

use funnelrt_controller::{ControlLaw, ZeroInput};
use funnelrt_shared::model::Model;
use funnelrt_shared::reference::Reference;
use funnelrt_shared::scenario::Scenario;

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
}

impl ControllerChoice {
    /// The name as written on the command line and in recordings.
    pub fn name(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::Ff => "ff",
            Self::Fb => "fb",
            Self::FfFb => "ff+fb",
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
    /// The controller is not part of this build yet.
    #[error("controller `{0}` is not available in this build (available: none)")]
    NotAvailable(ControllerChoice),
}

/// The control law for `choice` on `scenario`, built against the controller's NOMINAL `model`
/// (never the plant's) and the scenario's reference.
pub fn control_law<Mo, const N: usize, const L: usize, const M: usize>(
    choice: ControllerChoice,
    scenario: &Scenario,
    model: &Mo,
    reference: &Reference<M>,
) -> Result<Box<dyn ControlLaw<N, M>>, ControllerError>
where
    Mo: Model<N, L, M> + Clone + 'static,
{
    let _ = (scenario, model, reference);
    match choice {
        ControllerChoice::None => Ok(Box::new(ZeroInput)),
        ControllerChoice::Ff | ControllerChoice::Fb | ControllerChoice::FfFb => {
            Err(ControllerError::NotAvailable(choice))
        }
    }
}
