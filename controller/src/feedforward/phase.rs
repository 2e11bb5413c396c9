//! The phase of the zero dynamics at the initial rest, detected at setup: the eigenvalues of the
//! internal dynamics linearized at the internal equilibrium of y_ref(t0) (the same linearization
//! the generator splits, [`super::generate`]), what they decide and how setup prints them.
//!
//! - every eigenvalue in the open left half-plane: **minimum phase**, the feedforward integrates
//!   the internal dynamics forward and the minimum-phase funnel law fits;
//! - exactly one in the open right half-plane, none on the imaginary axis: **one saddle mode**,
//!   the feedforward solves the BVP of stable inversion and the non-minimum-phase law (with its
//!   certificate) fits;
//! - otherwise (two or more unstable modes, or one on the imaginary axis) neither law is built
//!   for the mechanism: setup refuses it.
//!
//! For a file model (`model = "PATH.xml"`) this is how a mechanism nobody wrote in Rust gets the
//! feedforward and the law that fit it (`docs/mechanisms.md`).

use funnelrt_shared::model::{Dimensions, Model};
use funnelrt_shared::scenario::{FeedbackLaw, Scenario, rest_output};
use funnelrt_shared::with_system;
use nalgebra::DMatrix;

use super::{BVP_METHOD, FORWARD_METHOD, FeedforwardError, Inversion};
use crate::funnel::setup::InternalModel;
use crate::internal::{InternalCoordinates, ZeroDynamics};

/// A real part within this distance of 0 (1/s, relative to the largest modulus plus 1) counts
/// as on the imaginary axis.
const AXIS_TOLERANCE: f64 = 1e-9;

/// What the eigenvalues at rest say.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PhaseKind {
    /// Every eigenvalue has a negative real part.
    MinimumPhase,
    /// Exactly one eigenvalue has a positive real part, none is on the imaginary axis.
    Saddle,
    /// Two or more unstable eigenvalues, or one on the imaginary axis: no law of funnelrt fits.
    Unsupported,
}

/// The zero dynamics' eigenvalues at the initial rest and their phase.
#[derive(Clone, Debug, PartialEq)]
pub struct RestPhase {
    /// Eigenvalues (re, im) of the linearized internal dynamics (1/s), largest real part first.
    pub eigenvalues: Vec<(f64, f64)>,
    /// Their phase.
    pub kind: PhaseKind,
}

/// Why the scenario's law does not fit the phase of its zero dynamics.
#[derive(Debug, thiserror::Error)]
pub enum PhaseError {
    /// The internal equilibrium or the linearization at rest failed.
    #[error(transparent)]
    Linearization(#[from] FeedforwardError),
    /// No law fits (two unstable modes, or a mode on the imaginary axis).
    #[error(
        "{file}: the zero dynamics at rest have eigenvalues {eigenvalues} 1/s ({unstable} with \
         real part >= 0): funnelrt's laws need every mode stable (law = \"minimum-phase\") or \
         exactly one saddle mode (law = \"non-minimum-phase\"); move the output (the site) or \
         the actuated joints"
    )]
    Unsupported {
        /// The scenario file.
        file: String,
        /// The eigenvalues, printed.
        eigenvalues: String,
        /// How many have a real part ≥ 0.
        unstable: usize,
    },
    /// `[control] law` names the law of the other phase.
    #[error(
        "{file}: [control] law = \"{law}\" but the zero dynamics at rest are {phase} \
         (eigenvalues {eigenvalues} 1/s): set law = \"{fits}\""
    )]
    LawDoesNotFit {
        /// The scenario file.
        file: String,
        /// The law the scenario names.
        law: &'static str,
        /// The phase, in words.
        phase: &'static str,
        /// The eigenvalues, printed.
        eigenvalues: String,
        /// The law that fits.
        fits: &'static str,
    },
}

impl RestPhase {
    /// The phase of eigenvalues (re, im) (sorted here, largest real part first).
    pub fn of(mut eigenvalues: Vec<(f64, f64)>) -> Self {
        eigenvalues.sort_by(|a, b| b.0.total_cmp(&a.0).then(b.1.total_cmp(&a.1)));
        let scale = 1.0
            + eigenvalues
                .iter()
                .map(|(r, i)| r.hypot(*i))
                .fold(0.0, f64::max);
        let on_axis = eigenvalues
            .iter()
            .any(|(r, _)| r.abs() <= AXIS_TOLERANCE * scale || !r.is_finite());
        let unstable = eigenvalues.iter().filter(|(r, _)| *r > 0.0).count();
        let kind = match (on_axis, unstable) {
            (false, 0) => PhaseKind::MinimumPhase,
            (false, 1) => PhaseKind::Saddle,
            _ => PhaseKind::Unsupported,
        };
        Self { eigenvalues, kind }
    }

    /// The phase in words.
    pub fn phase(&self) -> &'static str {
        match self.kind {
            PhaseKind::MinimumPhase => "stable (minimum phase)",
            PhaseKind::Saddle => "one saddle mode (non-minimum phase)",
            PhaseKind::Unsupported => "neither stable nor one saddle",
        }
    }

    /// The feedforward method this phase takes ([`super::GeneratorReport::method`]).
    pub fn feedforward_method(&self) -> &'static str {
        match self.kind {
            PhaseKind::MinimumPhase => FORWARD_METHOD,
            _ => BVP_METHOD,
        }
    }

    /// The funnel law that fits, `None` when none does.
    pub fn fitting_law(&self) -> Option<FeedbackLaw> {
        match self.kind {
            PhaseKind::MinimumPhase => Some(FeedbackLaw::MinimumPhase),
            PhaseKind::Saddle => Some(FeedbackLaw::NonMinimumPhase),
            PhaseKind::Unsupported => None,
        }
    }

    /// The eigenvalues as `+11.686, -7.402` (complex ones as `-8.667±18.927i`).
    pub fn eigenvalues_text(&self) -> String {
        let mut parts = Vec::new();
        let mut i = 0;
        while i < self.eigenvalues.len() {
            let (re, im) = self.eigenvalues[i];
            if im.abs() > 0.0 {
                parts.push(format!("{re:+.3}±{:.3}i", im.abs()));
                // Its conjugate follows it (sorted by real part, then imaginary part).
                i += 2;
            } else {
                parts.push(format!("{re:+.3}"));
                i += 1;
            }
        }
        parts.join(", ")
    }

    /// The setup line: eigenvalues, phase, feedforward method and law.
    pub fn describe(&self) -> String {
        let law = self
            .fitting_law()
            .map_or("no funnel law fits".into(), |l| format!("law {}", l.name()));
        format!(
            "zero dynamics at rest: eigenvalues {} 1/s, {}: feedforward {}, {law}",
            self.eigenvalues_text(),
            self.phase(),
            self.feedforward_method(),
        )
    }

    /// Checks that `law` is the one this phase fits (the funnel laws `fb` and `ff+fb` run),
    /// naming `file` and the law to set otherwise.
    pub fn check_law(&self, law: FeedbackLaw, file: &str) -> Result<(), PhaseError> {
        match self.fitting_law() {
            None => Err(PhaseError::Unsupported {
                file: file.into(),
                eigenvalues: self.eigenvalues_text(),
                unstable: self.eigenvalues.iter().filter(|(r, _)| *r >= 0.0).count(),
            }),
            Some(fits) if fits != law => Err(PhaseError::LawDoesNotFit {
                file: file.into(),
                law: law.name(),
                phase: self.phase(),
                eigenvalues: self.eigenvalues_text(),
                fits: fits.name(),
            }),
            Some(_) => Ok(()),
        }
    }
}

/// The phase of the scenario's NOMINAL model at its initial rest (y_ref at the horizon's start).
pub fn rest_phase(scenario: &Scenario) -> Result<RestPhase, FeedforwardError> {
    with_system!(&scenario.system, Mdl, |model, _, rest| {
        let reference = scenario.reference::<{ Mdl::M }>(rest_output(model, rest));
        rest_phase_for::<_, { Mdl::N }, { Mdl::L }, { Mdl::M }, { Mdl::K }, { 2 * Mdl::K }>(
            model,
            model.internal_coordinates(),
            reference,
            scenario.horizon,
            *rest,
        )
    })
}

/// [`rest_phase`] for one model; D = 2K is the internal state dimension.
fn rest_phase_for<
    Mdl,
    const N: usize,
    const L: usize,
    const M: usize,
    const K: usize,
    const D: usize,
>(
    model: &Mdl,
    coords: InternalCoordinates<N, K>,
    reference: funnelrt_shared::reference::Reference<M>,
    horizon: [f64; 2],
    q_rest: funnelrt_shared::model::Vector<N>,
) -> Result<RestPhase, FeedforwardError>
where
    Mdl: Model<N, L, M>,
{
    let inversion = Inversion {
        dynamics: ZeroDynamics::new(model, coords),
        reference,
        t0: horizon[0],
        period: horizon[1] - horizon[0],
        steps: 1,
    };
    let ends = inversion.ends::<D>(horizon, q_rest)?;
    let a = DMatrix::from_fn(D, D, |r, c| ends.jacobian[0][(r, c)]);
    let eigenvalues = a
        .complex_eigenvalues()
        .iter()
        .map(|z| (z.re, z.im))
        .collect();
    Ok(RestPhase::of(eigenvalues))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_phase_counts_the_unstable_modes_and_refuses_the_axis() {
        let stable = RestPhase::of(vec![(-1.3, 0.0), (-8.0, 0.0)]);
        assert_eq!(stable.kind, PhaseKind::MinimumPhase);
        assert_eq!(stable.fitting_law(), Some(FeedbackLaw::MinimumPhase));
        let saddle = RestPhase::of(vec![(-7.4, 0.0), (11.7, 0.0)]);
        assert_eq!(saddle.kind, PhaseKind::Saddle);
        assert_eq!(saddle.eigenvalues[0].0, 11.7, "largest real part first");
        assert_eq!(saddle.feedforward_method(), "bvp-lobatto3a");
        let two = RestPhase::of(vec![(2.0, 1.0), (2.0, -1.0)]);
        assert_eq!(two.kind, PhaseKind::Unsupported);
        assert_eq!(two.eigenvalues_text(), "+2.000±1.000i");
        assert_eq!(
            RestPhase::of(vec![(0.0, 3.0), (0.0, -3.0)]).kind,
            PhaseKind::Unsupported
        );
        let e = saddle
            .check_law(FeedbackLaw::MinimumPhase, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("s.toml") && e.contains("law = \"non-minimum-phase\""),
            "{e}"
        );
        assert!(
            saddle
                .check_law(FeedbackLaw::NonMinimumPhase, "s.toml")
                .is_ok()
        );
        let e = two
            .check_law(FeedbackLaw::NonMinimumPhase, "s.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("2 with real part >= 0"), "{e}");
    }
}
