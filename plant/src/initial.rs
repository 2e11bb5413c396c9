//! The plant's initial state from a scenario's `plant.initial` (`InitialState`), per model.
//!
//! Computed once at setup, in the plant's own (true) geometry, so that the state starts on the
//! plant's constraint manifold; the controller's nominal model only supplies the reference
//! points (the nominal rest configuration and its tip T0).

use funnelrt_model::model::car::{self, Car};
use funnelrt_model::model::fivebar::{self, FiveBar, idx};
use funnelrt_model::model::tree::TreeModel;
use funnelrt_model::model::{Matrix, Model, Vector, linalg};
use funnelrt_model::plant_spec::InitialState;
use glam::DVec2;

/// Why the initial state could not be formed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum InitialStateError {
    /// `plant.initial.kind = "feedforward"` but no feedforward state was supplied.
    #[error(
        "plant.initial: kind = \"feedforward\" needs the feedforward table's initial state, \
         and none was supplied (the feedforward is not available in this build or was not \
         computed for this run)"
    )]
    FeedforwardMissing,
    /// The requested tip is out of reach of the plant's linkage (or the tip Newton failed).
    #[error(
        "plant.initial: cannot assemble the plant with its tip at ({x}, {y}) m in the plant's \
         geometry (out of reach or no convergence)"
    )]
    TipUnreachable {
        /// Requested tip x (m).
        x: f64,
        /// Requested tip y (m).
        y: f64,
    },
    /// The initial state kind does not exist for this model.
    #[error("plant.initial: kind {kind} is not available for the {model} model")]
    NotForModel {
        /// The kind as written in the file.
        kind: &'static str,
        /// The model.
        model: &'static str,
    },
}

/// The plant's initial state per model, so that setup code generic over the model (inside
/// [`funnelrt_model::with_system`]) calls one function: [`car_initial`] or [`fivebar_initial`].
pub trait InitialStateOf<const N: usize>: Sized {
    /// Initial (q, v) of the plant `plant` for `initial`, with the nominal `model` and its rest
    /// configuration `rest` as the reference points and `feedforward` the table's first state.
    fn initial_state(
        model: &Self,
        plant: &Self,
        rest: &Vector<N>,
        initial: &InitialState,
        feedforward: Option<(Vector<N>, Vector<N>)>,
    ) -> Result<(Vector<N>, Vector<N>), InitialStateError>;
}

impl InitialStateOf<{ car::N }> for Car {
    fn initial_state(
        _model: &Self,
        _plant: &Self,
        _rest: &Vector<{ car::N }>,
        initial: &InitialState,
        feedforward: Option<(Vector<{ car::N }>, Vector<{ car::N }>)>,
    ) -> Result<(Vector<{ car::N }>, Vector<{ car::N }>), InitialStateError> {
        car_initial(initial, feedforward)
    }
}

impl InitialStateOf<{ fivebar::N }> for FiveBar {
    fn initial_state(
        model: &Self,
        plant: &Self,
        rest: &Vector<{ fivebar::N }>,
        initial: &InitialState,
        feedforward: Option<(Vector<{ fivebar::N }>, Vector<{ fivebar::N }>)>,
    ) -> Result<(Vector<{ fivebar::N }>, Vector<{ fivebar::N }>), InitialStateError> {
        fivebar_initial(model, plant, rest, initial, feedforward)
    }
}

/// A mechanism file's plant: `rest` assembles it with the tip at the nominal rest tip and the
/// free joint (the internal coordinate, [`funnelrt_model::mechanism::Mechanism::free_joints`])
/// at its nominal rest value; `tip-offset` with the tip at the nominal rest tip + offset and
/// the free joint at the plant's spring rest (`springref`); both at rest and in the plant's
/// own geometry; `feedforward`: the state supplied.
impl<const N: usize, const L: usize, const M: usize> InitialStateOf<N> for TreeModel<N, L, M> {
    fn initial_state(
        model: &Self,
        plant: &Self,
        rest: &Vector<N>,
        initial: &InitialState,
        feedforward: Option<(Vector<N>, Vector<N>)>,
    ) -> Result<(Vector<N>, Vector<N>), InitialStateError> {
        let mut tip = Vector::<M>::zeros();
        model.output(rest, &mut tip);
        let unreachable = |tip: &Vector<M>| InitialStateError::TipUnreachable {
            x: tip[0],
            y: tip[1],
        };
        let free = plant.mechanism().free_joints();
        let (j, at_rest) = match (initial, free.as_slice()) {
            (InitialState::Feedforward, _) => {
                return feedforward.ok_or(InitialStateError::FeedforwardMissing);
            }
            (InitialState::CarOffset { .. }, _) => {
                return Err(InitialStateError::NotForModel {
                    kind: "\"car-offset\"",
                    model: "mechanism file",
                });
            }
            (_, &[j]) => (j, rest[j]),
            _ => return Err(unreachable(&tip)),
        };
        let internal = match initial {
            InitialState::TipOffset { tip_offset } => {
                tip[0] += tip_offset[0];
                tip[1] += tip_offset[1];
                plant.mechanism().joints[j].springref
            }
            _ => at_rest,
        };
        let q = assemble(plant, rest, &tip, (j, internal)).ok_or_else(|| unreachable(&tip))?;
        Ok((q, Vector::zeros()))
    }
}

/// The configuration near `guess` where the loops close, the output is `tip` and coordinate
/// `j` has `value` (N = L + M + 1 equations), by Newton's method on [g; h − tip; q_j − value]
/// with the Jacobian [G; h'; e_j]; `None` without convergence to 1e-13 in 50 steps.
fn assemble<const N: usize, const L: usize, const M: usize>(
    plant: &TreeModel<N, L, M>,
    guess: &Vector<N>,
    tip: &Vector<M>,
    (j, value): (usize, f64),
) -> Option<Vector<N>> {
    if L + M + 1 != N {
        return None;
    }
    let mut q = *guess;
    q[j] = value;
    let (mut g, mut y) = (Vector::<L>::zeros(), Vector::<M>::zeros());
    let (mut g_jac, mut y_jac) = (Matrix::<L, N>::zeros(), Matrix::<M, N>::zeros());
    for _ in 0..50 {
        plant.constraints(&q, &mut g);
        plant.output(&q, &mut y);
        let mut residual = Vector::<N>::zeros();
        residual.rows_mut(0, L).copy_from(&g);
        residual.rows_mut(L, M).copy_from(&(y - tip));
        residual[N - 1] = q[j] - value;
        if residual.norm() < 1e-13 {
            return Some(q);
        }
        plant.constraint_jacobian(&q, &mut g_jac);
        plant.output_jacobian(&q, &mut y_jac);
        let mut jac = Matrix::<N, N>::zeros();
        jac.rows_mut(0, L).copy_from(&g_jac);
        jac.rows_mut(L, M).copy_from(&y_jac);
        jac[(N - 1, j)] = 1.0;
        q -= linalg::solve_vector(&jac, &residual)?;
    }
    None
}

/// Initial (q, v) of the car: `rest` is [`Car::rest`] (q = 0), v = 0; `car-offset` the same with
/// the car position displaced.
pub fn car_initial(
    initial: &InitialState,
    feedforward: Option<(Vector<{ car::N }>, Vector<{ car::N }>)>,
) -> Result<(Vector<{ car::N }>, Vector<{ car::N }>), InitialStateError> {
    match initial {
        InitialState::Rest => Ok((Car::rest(), Vector::zeros())),
        InitialState::CarOffset { car_offset } => {
            let mut q = Car::rest();
            q[0] += car_offset;
            Ok((q, Vector::zeros()))
        }
        InitialState::Feedforward => feedforward.ok_or(InitialStateError::FeedforwardMissing),
        InitialState::TipOffset { .. } => Err(InitialStateError::NotForModel {
            kind: "\"tip-offset\"",
            model: "car",
        }),
    }
}

/// Initial (q, v) of the five-bar plant. `rest`: at rest with the end point at the nominal P0
/// and the nominal tool angle, assembled in the plant's geometry (equal to `rest` when the plant
/// is the nominal model); `tip-offset`: at rest, tool at its spring rest angle, tip at the
/// nominal T0 + offset, assembled in the plant's geometry; `feedforward`: the state supplied.
pub fn fivebar_initial(
    model: &FiveBar,
    plant: &FiveBar,
    rest: &Vector<{ fivebar::N }>,
    initial: &InitialState,
    feedforward: Option<(Vector<{ fivebar::N }>, Vector<{ fivebar::N }>)>,
) -> Result<(Vector<{ fivebar::N }>, Vector<{ fivebar::N }>), InitialStateError> {
    let p0 = model.end_point(rest);
    match initial {
        InitialState::Rest => {
            let q = plant.assemble(p0, rest[idx::PSI]).ok_or({
                let t = model.tip(rest);
                InitialStateError::TipUnreachable { x: t.x, y: t.y }
            })?;
            Ok((q, Vector::zeros()))
        }
        InitialState::TipOffset { tip_offset } => {
            let tip = model.tip(rest) + DVec2::from_array(*tip_offset);
            let q = plant
                .assemble_at_tip(tip, p0)
                .ok_or(InitialStateError::TipUnreachable { x: tip.x, y: tip.y })?;
            Ok((q, Vector::zeros()))
        }
        InitialState::CarOffset { .. } => Err(InitialStateError::NotForModel {
            kind: "\"car-offset\"",
            model: "fivebar",
        }),
        InitialState::Feedforward => feedforward.ok_or(InitialStateError::FeedforwardMissing),
    }
}
