//! One plant period: publish the measured state, take the newest valid input (or the safe one),
//! record, integrate one hold interval.

use funnelrt_shared::model::Vector;
use funnelrt_shared::msg::{ControlInput, NO_SEQ, PlantStatus, Reject, StateMsg};
use funnelrt_shared::process::{Inbox, Received};
use funnelrt_shared::services::Sender;
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;

use funnelrt_plant::{Plant, StepError};

use crate::counters::PlantCounters;
use crate::record::{PlantLog, PlantRecord};

/// What is fixed for the whole run of a plant loop.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlantLoopModel<const M: usize> {
    /// Hold interval T (the scenario's control period).
    pub period: Nanos,
    /// Inputs older than this (since the last new valid one arrived, on this host's clock) are
    /// stale: the safe input is applied instead. So is an input that answers a state more than
    /// this many periods (rounded down) before the one just published: it was held up on the
    /// way (a backlog after a network outage), however recently it arrived.
    pub input_timeout: Nanos,
    /// The input applied when none is valid and fresh.
    pub safe_input: Vector<M>,
    /// Inputs with any |u| entry beyond this are rejected as out of range (actuator limit).
    pub input_bound: f64,
}

/// The mutable state of a plant loop and its ports.
pub struct PlantLoop<'a, const N: usize, const M: usize, P: Plant<N, M> + ?Sized> {
    model: PlantLoopModel<M>,
    plant: &'a mut P,
    state_tx: Sender<StateMsg>,
    inbox: Inbox<ControlInput>,
    session: u64,
    meas: Measurement<N, M>,
    input: Option<ControlInput>,
    input_arrival: Nanos,
    /// The seq, status and input of the step that ended at the current state.
    last_step: (u64, PlantStatus, Vector<M>),
    published_seq: u64,
    counters: PlantCounters,
    log: PlantLog<N, M>,
}

impl<'a, const N: usize, const M: usize, P: Plant<N, M> + ?Sized> PlantLoop<'a, N, M, P> {
    /// Assembles the loop; `log_rows` rows are preallocated here.
    pub fn new(
        model: PlantLoopModel<M>,
        plant: &'a mut P,
        ports: super::PlantPorts,
        session: u64,
        log_rows: usize,
    ) -> Self {
        let (state_tx, input_rx) = ports;
        Self {
            model,
            plant,
            state_tx,
            inbox: Inbox::new(input_rx),
            session,
            meas: Measurement::default(),
            input: None,
            input_arrival: Nanos::ZERO,
            last_step: (NO_SEQ, PlantStatus::OK, Vector::zeros()),
            published_seq: 0,
            counters: PlantCounters::default(),
            log: PlantLog::with_capacity(log_rows),
        }
    }

    /// Takes the newest input if it is valid and new (arrived at `now`); counts rejections.
    /// Returns the rejection of the newest message, if it was rejected.
    ///
    /// # Allocation
    /// None.
    pub fn poll_input(&mut self, now: Nanos) -> Option<Reject> {
        let bound = self.model.input_bound;
        match self.inbox.receive(|msg| msg.check::<M>(bound)) {
            Received::Newer(msg) | Received::NewSession(msg) => {
                if self.input.is_none_or(|i| i.session != msg.session) {
                    self.counters.sessions += 1;
                }
                self.input = Some(msg);
                self.input_arrival = now;
                None
            }
            Received::Nothing => None,
            Received::Rejected(reject) => Some(reject),
        }
    }

    /// The hold interval T.
    pub fn period(&self) -> Nanos {
        self.model.period
    }

    /// The input timeout (also how far behind its grid the plant may be and still publish).
    pub fn input_timeout(&self) -> Nanos {
        self.model.input_timeout
    }

    /// The newest accepted input, if any.
    pub fn input(&self) -> Option<&ControlInput> {
        self.input.as_ref()
    }

    /// Measures the current state and publishes it as step `seq`, stamped with `now()`.
    ///
    /// # Allocation
    /// None.
    pub fn publish_state(&mut self, seq: u64, now: impl Fn() -> Nanos) -> Nanos {
        self.plant.measure(&mut self.meas);
        let (input_seq, status, applied) = self.last_step;
        let mut msg = StateMsg::from_measurement(&self.meas, &applied);
        msg.session = self.session;
        msg.seq = seq;
        msg.status = status.0;
        msg.input_seq = input_seq;
        msg.stamp = now();
        if self.state_tx.send(&msg).is_err() {
            self.counters.io_faults += 1;
        }
        self.published_seq = seq;
        msg.stamp
    }

    /// Records the state of step `seq` as not published: the plant is more than its input
    /// timeout behind its grid (catching up), so the state is history by the time it would
    /// arrive (a controller that took it would plan on a past the plant has already left);
    /// later states supersede it. The step that follows is recorded and checked against `seq` as if it
    /// had been published. Counted in [`PlantCounters::superseded_states`].
    ///
    /// # Allocation
    /// None.
    pub fn supersede_state(&mut self, seq: u64) {
        self.published_seq = seq;
        self.counters.superseded_states += 1;
    }

    /// Applies the newest input to the state just published (`seq`), read at `now`, and, when
    /// `integrate`, advances the plant by one hold interval. Records one row with `published`,
    /// the stamp of the state.
    ///
    /// The input is the newest valid one unless none arrived within `input_timeout`; then the
    /// safe input ([`PlantStatus::SAFE_INPUT`]). An input that answers an older state is used
    /// but flagged [`PlantStatus::LATE_INPUT`].
    ///
    /// # Allocation
    /// None.
    pub fn apply_and_step(
        &mut self,
        published: Nanos,
        now: Nanos,
        integrate: bool,
    ) -> Result<PlantStatus, StepError> {
        let mut status = PlantStatus::OK;
        if self.poll_input(now).is_some() {
            status.insert(PlantStatus::INPUT_REJECTED);
        }
        let timeout = self.model.input_timeout;
        let max_lag = (timeout.0 / self.model.period.0.max(1)).max(0) as u64;
        let arrived = self.input.filter(|_| now - self.input_arrival <= timeout);
        let aged = arrived.is_some_and(|i| {
            i.state_seq != NO_SEQ && self.published_seq.saturating_sub(i.state_seq) > max_lag
        });
        let fresh = arrived.filter(|_| !aged);
        let (command, input_seq, answered) = match fresh {
            Some(i) => {
                if i.state_seq != self.published_seq {
                    status.insert(PlantStatus::LATE_INPUT);
                }
                (i.command::<M>(), i.seq, i.state_seq)
            }
            None => {
                status.insert(PlantStatus::SAFE_INPUT);
                let safe = Command {
                    u: self.model.safe_input,
                    ..Command::default()
                };
                (safe, NO_SEQ, NO_SEQ)
            }
        };
        let state = *self.plant.state();
        let truth = self.plant.truth();
        self.log.push(&PlantRecord {
            seq: self.published_seq,
            t: state.t,
            published,
            input_read: now,
            status,
            input_seq,
            answered_state_seq: answered,
            q: state.q,
            v: state.v,
            y: truth.y,
            g_norm: truth.g_norm,
            gv_norm: truth.gv_norm,
            command,
        });
        if !integrate {
            return Ok(status);
        }
        if status.contains(PlantStatus::SAFE_INPUT) {
            self.counters.safe_steps += 1;
        }
        if aged {
            self.counters.aged_inputs += 1;
        }
        if status.contains(PlantStatus::LATE_INPUT) {
            self.counters.late_inputs += 1;
        }
        let result = self.plant.step(&command.u, self.model.period);
        if result.is_err() {
            status.insert(PlantStatus::INTEGRATION_FAILED);
        }
        self.counters.steps += 1;
        self.last_step = (input_seq, status, command.u);
        result.map(|()| status)
    }

    /// The counters so far.
    pub fn counters(&self) -> PlantCounters {
        PlantCounters {
            rejected: self.inbox.rejected(),
            io_faults: self.counters.io_faults + self.inbox.io_faults(),
            ..self.counters
        }
    }

    /// The per-step log.
    pub fn log(&self) -> &PlantLog<N, M> {
        &self.log
    }
}
