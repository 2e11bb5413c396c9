//! A plant that replays a recorded run, one recorded state per step, whatever the controller
//! commands (`funnelrt run --plant replay:<file>`), from either log of the run:
//!
//! - `plant.csv`: the TRUE state of every plant period. For a run with sensor noise these are
//!   not what the controller measured.
//! - `controller.csv`: the MEASURED states the controller ran its law on, in the order it ran
//!   it, each once (with their own times). A controller fed these commands what it commanded
//!   then, bit for bit (the CSVs hold shortest round-trip decimals), also for a noisy run and
//!   also where load made the recorded controller skip a state: a regression check for
//!   control-law changes that needs no plant.

use std::io::{self, BufRead};

use funnelrt_shared::model::Vector;
use funnelrt_shared::msg::{NO_SEQ, PlantStatus};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;

use funnelrt_plant::{Plant, PlantState, StepError, Truth};

use crate::{PlantLog, PlantRecord, read_plant_csv};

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
    /// A replay of a `plant.csv` or a `controller.csv` (told apart by the header).
    pub fn read_csv(input: impl BufRead) -> io::Result<Self> {
        let mut lines = input.lines();
        let header = lines.next().transpose()?.unwrap_or_default();
        let invalid = |what: String| io::Error::new(io::ErrorKind::InvalidData, what);
        let rows = if header == PlantLog::<N, M>::header() {
            let text = std::iter::once(Ok(header))
                .chain(lines)
                .collect::<io::Result<Vec<String>>>()?
                .join("\n");
            read_plant_csv::<N, M>(text.as_bytes())?.rows().to_vec()
        } else if header.starts_with("cycle,") {
            measured_states::<N, M>(&header, lines)?
        } else {
            return Err(invalid(
                "neither a plant.csv of this model nor a controller.csv".into(),
            ));
        };
        Self::from_rows(rows).map_err(|e| invalid(e.to_string()))
    }

    fn from_rows(rows: Vec<PlantRecord<N, M>>) -> Result<Self, ReplayError> {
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

/// The measured states of a `controller.csv` the law ran on: the first row answering each
/// state, in order.
fn measured_states<const N: usize, const M: usize>(
    header: &str,
    lines: impl Iterator<Item = io::Result<String>>,
) -> io::Result<Vec<PlantRecord<N, M>>> {
    let names: Vec<&str> = header.split(',').collect();
    let col = |name: String| {
        names.iter().position(|h| *h == name).ok_or_else(|| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("controller.csv: no column {name}"),
            )
        })
    };
    let cols = |prefix: &str, count: usize| -> io::Result<Vec<usize>> {
        (1..=count).map(|i| col(format!("{prefix}{i}"))).collect()
    };
    let (seq_col, t_col) = (col("state_seq".into())?, col("state_t_ns".into())?);
    let (qc, vc, yc) = (cols("mq", N)?, cols("mv", N)?, cols("my", M)?);
    let mut rows = Vec::new();
    let mut last = None;
    for (i, line) in lines.enumerate() {
        let line = line?;
        let f: Vec<&str> = line.split(',').collect();
        let bad = |what: &str| {
            io::Error::new(
                io::ErrorKind::InvalidData,
                format!("controller.csv line {}: {what}", i + 2),
            )
        };
        let field = |c: usize| f.get(c).copied().ok_or_else(|| bad("too few fields"));
        let seq = field(seq_col)?;
        if seq.is_empty() || last == Some(seq.to_owned()) {
            continue;
        }
        last = Some(seq.to_owned());
        let num =
            |c: usize| -> io::Result<f64> { field(c)?.parse().map_err(|_| bad("not a number")) };
        let vector =
            |cs: &[usize]| -> io::Result<Vec<f64>> { cs.iter().map(|&c| num(c)).collect() };
        rows.push(PlantRecord {
            seq: rows.len() as u64,
            t: Nanos(field(t_col)?.parse().map_err(|_| bad("not a time"))?),
            published: Nanos::ZERO,
            input_read: Nanos::ZERO,
            status: PlantStatus::OK,
            input_seq: NO_SEQ,
            answered_state_seq: NO_SEQ,
            q: Vector::<N>::from_column_slice(&vector(&qc)?),
            v: Vector::<N>::from_column_slice(&vector(&vc)?),
            y: Vector::<M>::from_column_slice(&vector(&yc)?),
            g_norm: f64::NAN,
            gv_norm: f64::NAN,
            command: Command::default(),
        });
    }
    Ok(rows)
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_controller_log_replays_each_answered_state_once_in_order_with_its_exact_numbers() {
        let csv = "cycle,state_seq,state_t_ns,u1,mq1,mv1,my1\n\
                   0,,,0,0,0,0\n\
                   1,0,0,0.5,0.1,0.2,0.30000000000000004\n\
                   2,0,0,0.5,0.1,0.2,0.30000000000000004\n\
                   3,2,2000000,0.5,-1e-7,5,7\n";
        let mut plant = ReplayPlant::<1, 1>::read_csv(csv.as_bytes()).unwrap();
        assert_eq!(plant.steps(), 1, "two distinct answered states");
        let mut m = Measurement::<1, 1>::default();
        plant.measure(&mut m);
        assert_eq!(
            (m.t, m.q[0], m.v[0], m.y[0]),
            (Nanos(0), 0.1, 0.2, 0.30000000000000004)
        );
        plant
            .step(&Vector::<1>::new(9.0), Nanos(1_000_000))
            .unwrap();
        plant.measure(&mut m);
        assert_eq!(
            (m.t, m.q[0], m.v[0], m.y[0]),
            (Nanos(2_000_000), -1e-7, 5.0, 7.0)
        );
        // Past the end the last state is held, its time advancing.
        plant
            .step(&Vector::<1>::new(9.0), Nanos(1_000_000))
            .unwrap();
        plant.measure(&mut m);
        assert_eq!((m.t, m.q[0]), (Nanos(3_000_000), -1e-7));
    }

    #[test]
    fn a_file_that_is_neither_log_is_refused() {
        assert!(ReplayPlant::<1, 1>::read_csv("a,b\n1,2\n".as_bytes()).is_err());
        assert!(ReplayPlant::<1, 1>::read_csv("cycle,state_seq\n".as_bytes()).is_err());
    }
}
