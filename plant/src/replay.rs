//! A plant that replays a recorded run: the states of a `plant.csv`, in order, one per step.
//!
//! Behind the real-time plant process (`funnelrt run --plant replay:<plant.csv>`) it publishes
//! the recorded states at the rate, whatever the controller commands, so a controller fed the
//! states it once answered must command what it commanded then, bit for bit (the CSV holds
//! shortest round-trip decimals). A regression check for control-law changes that needs no
//! plant. It replays the TRUE states of the recording: for a run with sensor noise these are not
//! what that controller measured, so replay a noise-free run.

use funnelrt_shared::model::Vector;
use funnelrt_shared::signals::Measurement;
use funnelrt_shared::time::Nanos;

use crate::integrator::StepError;
use crate::plant::{Plant, PlantState, Truth};
use crate::process::{PlantLog, PlantRecord};

/// The recorded rows and the one being replayed.
#[derive(Clone, Debug, PartialEq)]
pub struct ReplayPlant<const N: usize, const M: usize> {
    rows: Vec<PlantRecord<N, M>>,
    index: usize,
    state: PlantState<N>,
}

/// Why a recording cannot be replayed.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ReplayError {
    /// The recording holds no state.
    #[error("the recording holds no state")]
    Empty,
}

impl<const N: usize, const M: usize> ReplayPlant<N, M> {
    /// A replay of `log` from its first row.
    pub fn new(log: &PlantLog<N, M>) -> Result<Self, ReplayError> {
        let rows = log.rows().to_vec();
        let first = rows.first().ok_or(ReplayError::Empty)?;
        let state = PlantState {
            t: first.t,
            q: first.q,
            v: first.v,
        };
        Ok(Self {
            rows,
            index: 0,
            state,
        })
    }

    /// Steps the recording holds (rows − 1).
    pub fn steps(&self) -> usize {
        self.rows.len() - 1
    }

    fn row(&self) -> &PlantRecord<N, M> {
        &self.rows[self.index]
    }
}

impl<const N: usize, const M: usize> Plant<N, M> for ReplayPlant<N, M> {
    fn state(&self) -> &PlantState<N> {
        &self.state
    }

    /// Replaces the current state; the next step continues with the next recorded row.
    fn set_state(&mut self, state: PlantState<N>) -> Result<(), StepError> {
        if !state.q.iter().chain(state.v.iter()).all(|x| x.is_finite()) {
            return Err(StepError::NonFiniteState);
        }
        self.state = state;
        Ok(())
    }

    /// Moves to the next recorded row (the input is ignored; past the last row the last state
    /// is held, with its time advanced by `hold`).
    fn step(&mut self, _u: &Vector<M>, hold: Nanos) -> Result<(), StepError> {
        if self.index + 1 < self.rows.len() {
            self.index += 1;
            let row = self.row();
            self.state = PlantState {
                t: row.t,
                q: row.q,
                v: row.v,
            };
        } else {
            self.state.t = self.state.t + hold;
        }
        Ok(())
    }

    fn measure(&mut self, out: &mut Measurement<N, M>) {
        out.t = self.state.t;
        out.q = self.state.q;
        out.v = self.state.v;
        out.y = self.row().y;
    }

    fn truth(&self) -> Truth<M> {
        let row = self.row();
        Truth {
            y: row.y,
            g_norm: row.g_norm,
            gv_norm: row.gv_norm,
        }
    }
}
