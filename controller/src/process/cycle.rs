//! One controller cycle: newest state in, checks, law, input and telemetry out, one log row.
//!
//! The transport ends here: the law only ever sees a [`Measurement`] and writes a [`Command`].

use funnelrt_shared::model::Vector;
use funnelrt_shared::msg::{ControlInput, ControllerTelemetry, NO_SEQ, StateMsg};
use funnelrt_shared::process::{Inbox, Received};
use funnelrt_shared::services::{Latest, Sender};
use funnelrt_shared::signals::{Command, ControlStatus, Measurement, Tracking};
use funnelrt_shared::time::Nanos;

use super::counters::Counters;
use super::record::{CycleLog, CycleRecord, StaleEpisode, StaleLog};
use crate::ControlLaw;

/// What is fixed for the whole run of a controller loop.
#[derive(Clone, Debug, PartialEq)]
pub struct LoopModel<const M: usize> {
    /// Control period T.
    pub period: Nanos,
    /// A state is stale when the newest valid one was received this many periods ago or more
    /// (the grid point at or before the wake-up of the cycle that took it, against this
    /// cycle's deadline, both on this host's clock:
    /// the peer's stamp is not used, so the plant may run on another host with another
    /// clock), and a new state is refused as aged when its sequence number advanced more than
    /// this many periods less than the time since the last one accepted.
    pub stale_periods: u32,
    /// For this many periods after a state became stale, the law's feedforward at the
    /// predicted time is commanded open loop (status [`ControlStatus::OPEN_LOOP`]) before the
    /// safe input; 0 = the safe input at once. Laws without a feedforward go safe at once.
    pub stale_grace_periods: u32,
    /// The input commanded while the state is stale or missing (feedback off).
    pub safe_input: Vector<M>,
    /// States with any |q|, |v| or |y| entry beyond this are rejected as out of range.
    pub state_bound: f64,
    /// The loop is done once it answered a state with `t ≥ t_end`.
    pub t_end: Nanos,
}

/// The mutable state of a controller loop and its ports. Built at setup, then [`Self::cycle`]
/// is called once per period.
pub struct ControllerLoop<'a, const N: usize, const M: usize, L: ControlLaw<N, M> + ?Sized> {
    model: LoopModel<M>,
    law: &'a mut L,
    inbox: Inbox<StateMsg>,
    input_tx: Sender<ControlInput>,
    telemetry_tx: Sender<ControllerTelemetry>,
    session: u64,
    meas: Measurement<N, M>,
    command: Command<M>,
    last_state: Option<StateMsg>,
    /// When `last_state` was taken, on this host's deadline grid: its local receive time.
    received_at: Nanos,
    /// The newest state refused as aged and when: to tell a backlog from a shifted sender,
    /// and to take it a cycle later if nothing newer came.
    last_aged: Option<(StateMsg, Nanos)>,
    stale: bool,
    /// The deadline misses counted when the open stale episode was detected.
    misses_at_stale: u64,
    done: bool,
    previous_wake: Option<Nanos>,
    counters: Counters,
    log: CycleLog<N, M>,
    stale_log: StaleLog,
}

/// The state a cycle's input answers (seq [`NO_SEQ`], times zero: none, or stale).
#[derive(Clone, Copy, Debug)]
struct Answered {
    seq: u64,
    t: Nanos,
    stamp: Nanos,
}

/// What one cycle did, for the caller's loop control.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct CycleOutcome {
    /// Status bits of the published input.
    pub status: ControlStatus,
    /// The law ran on a new state in this cycle.
    pub law_ran: bool,
    /// A state with `t ≥ t_end` has been answered: the run is complete.
    pub done: bool,
}

impl<'a, const N: usize, const M: usize, L: ControlLaw<N, M> + ?Sized> ControllerLoop<'a, N, M, L> {
    /// The law (for its certificate and first breach at the end of the run).
    pub fn law(&self) -> &L {
        self.law
    }

    /// Assembles the loop from open ports; `log_rows` rows of log are preallocated here.
    pub fn new(
        model: LoopModel<M>,
        law: &'a mut L,
        ports: (
            Latest<StateMsg>,
            Sender<ControlInput>,
            Sender<ControllerTelemetry>,
        ),
        session: u64,
        log_rows: usize,
    ) -> Self {
        let (state_rx, input_tx, telemetry_tx) = ports;
        let command = Command {
            u: model.safe_input,
            status: ControlStatus::STALE_MEASUREMENT,
            ..Command::default()
        };
        Self {
            model,
            law,
            inbox: Inbox::new(state_rx),
            input_tx,
            telemetry_tx,
            session,
            meas: Measurement::default(),
            command,
            last_state: None,
            received_at: Nanos::ZERO,
            last_aged: None,
            stale: false,
            misses_at_stale: 0,
            done: false,
            previous_wake: None,
            counters: Counters::default(),
            log: CycleLog::with_capacity(log_rows),
            stale_log: StaleLog::with_capacity(64),
        }
    }

    /// Reads the newest state and returns it if it is valid, new and not aged (the inbox
    /// counts rejections), taken at the cycle of `deadline` woken at `wake`.
    fn fresh_state(&mut self, deadline: Nanos, wake: Nanos) -> Option<StateMsg> {
        let bound = self.model.state_bound;
        // The receive time on the deadline grid: the last grid point at or before the wake-up
        // (the deadline itself unless the cycle woke a period late or more).
        let period = self.model.period.0.max(1);
        let taken = deadline + Nanos((wake - deadline).0.max(0) / period * period);
        let msg = match self.inbox.receive(|msg| msg.check::<N, M>(bound)) {
            Received::Newer(msg) if self.aged(&msg, taken) => {
                self.counters.aged_states += 1;
                self.last_aged = Some((msg, taken));
                return None;
            }
            Received::Newer(msg) => msg,
            Received::NewSession(msg) => {
                self.counters.sessions += 1;
                msg
            }
            // A state refused as aged that is still the newest a cycle later is the last of a
            // burst (a lagging plant that caught up, or one that published its last state and
            // ended): not current by this clock, but the newest there is, so it is taken now
            // (the law resumes on it) instead of running stale for good.
            Received::Nothing => match self.last_aged {
                Some((msg, at)) if taken > at => msg,
                _ => return None,
            },
            Received::Rejected(_) => return None,
        };
        self.last_aged = None;
        self.received_at = taken;
        Some(msg)
    }

    /// Freshness from the local clock and the sequence alone: the plant publishes one state
    /// per period, so a newer state of the same session whose `seq` advanced more than
    /// `stale_periods` less than the periods since the last accepted one was held up on the
    /// way (a backlog after an outage). Unless the states since the last refused one advanced
    /// with the clock (within a period): then the sender is live and only shifted against this
    /// grid (it lost periods), and its states are current again. A refused state that nothing
    /// newer follows within a cycle is taken then ([`Self::fresh_state`]).
    fn aged(&self, msg: &StateMsg, taken: Nanos) -> bool {
        let Some(last) = self.last_state else {
            return false;
        };
        let period = self.model.period.0.max(1);
        let lag = |seq: u64, at: Nanos| {
            let elapsed = (taken - at).0.div_euclid(period);
            elapsed.saturating_sub(i64::try_from(msg.seq.saturating_sub(seq)).unwrap_or(i64::MAX))
        };
        if let Some((aged, at)) = self.last_aged
            && taken > at
            && lag(aged.seq, at).abs() <= 1
        {
            return false;
        }
        lag(last.seq, self.received_at) > i64::from(self.model.stale_periods)
    }

    /// One cycle at `deadline`, woken at `wake`; `now` is the clock (injected so tests and the
    /// allocation proof can drive it).
    ///
    /// New valid state → the law runs on it. Newest state older than `stale_periods` periods
    /// → for `stale_grace_periods` more periods the law's feedforward at the predicted time
    /// (open loop, [`ControlStatus::OPEN_LOOP`]), then the safe input with feedback off; no
    /// state yet → the safe input; both with status [`ControlStatus::STALE_MEASUREMENT`]. In
    /// between, the previous command is held.
    ///
    /// # Allocation
    /// None: the ports, the law and the preallocated logs only.
    pub fn cycle(&mut self, deadline: Nanos, wake: Nanos, now: impl Fn() -> Nanos) -> CycleOutcome {
        let fresh = self.fresh_state(deadline, wake);
        self.run_cycle(fresh, deadline, wake, now)
    }

    /// State-triggered operation instead of time-triggered: one cycle with deadline and wake-up
    /// at the arrival of a new valid state, or nothing (`None`) when none has arrived. For a
    /// caller that busy-polls for states, e.g. the round-trip benchmark, which must not see the
    /// state through a second subscriber.
    ///
    /// # Allocation
    /// None, as [`Self::cycle`].
    pub fn cycle_on_new_state(&mut self, now: impl Fn() -> Nanos) -> Option<CycleOutcome> {
        let t = now();
        let fresh = self.fresh_state(t, t)?;
        Some(self.run_cycle(Some(fresh), t, t, now))
    }

    /// The cycle after the state was read: law or stale handling, input, telemetry, log row.
    fn run_cycle(
        &mut self,
        fresh: Option<StateMsg>,
        deadline: Nanos,
        wake: Nanos,
        now: impl Fn() -> Nanos,
    ) -> CycleOutcome {
        let cycle = self.counters.cycles;
        self.counters.cycles += 1;
        let law_ran = match fresh {
            Some(state) => {
                self.answer(state, cycle);
                true
            }
            None => {
                self.without_new_state(cycle, deadline);
                false
            }
        };
        let answered = match (self.last_state, self.stale) {
            (Some(s), false) => Answered {
                seq: s.seq,
                t: s.t,
                stamp: s.stamp,
            },
            _ => Answered {
                seq: NO_SEQ,
                t: Nanos::ZERO,
                stamp: Nanos::ZERO,
            },
        };
        let publish = self.publish_input(cycle, &answered, deadline, now);
        if self.stale {
            self.stale_log
                .count_misses(self.counters.deadline_misses - self.misses_at_stale);
        }
        let (e_norm, funnel) = self.publish_telemetry(cycle, &answered, deadline, wake, publish);
        self.previous_wake = Some(wake);
        self.log.push(&CycleRecord {
            cycle,
            deadline,
            wake,
            publish,
            state_seq: answered.seq,
            state_t: answered.t,
            state_stamp: answered.stamp,
            status: self.command.status,
            command: self.command,
            e_norm,
            funnel,
            meas: self.meas,
        });
        CycleOutcome {
            status: self.command.status,
            law_ran,
            done: self.done,
        }
    }

    /// A new valid state: the law runs on it, resumed first when the state comes after a gap
    /// ([`Self::after_gap`]); a stale episode ends; the run is done once the state reaches
    /// `t_end`.
    fn answer(&mut self, state: StateMsg, cycle: u64) {
        self.meas = state.measurement();
        if self.after_gap(&state) {
            self.law.resume();
            self.counters.resumes += 1;
        }
        self.law.step(&self.meas, &mut self.command);
        self.last_state = Some(state);
        self.counters.law_cycles += 1;
        if self.stale {
            self.stale = false;
            self.stale_log.close(cycle);
        }
        if state.t >= self.model.t_end {
            self.done = true;
        }
    }

    /// Whether `state` follows a gap in the plant's states: the same plant session as the last
    /// state, and either the state went stale in between or the plant's time advanced more
    /// than `stale_periods` periods since (a plant that was paused and caught up, a backlog).
    /// A new session is no gap: its time starts over, and the law restarts on that by itself.
    fn after_gap(&self, state: &StateMsg) -> bool {
        let Some(last) = self.last_state else {
            return false;
        };
        let max_step = self.model.period.times(i64::from(self.model.stale_periods));
        last.session == state.session && (self.stale || state.t - last.t > max_step)
    }

    /// No new state: hold the command while the newest one is fresh; when it is stale (or there
    /// is none yet) the feedforward open loop within the grace period, else the safe input,
    /// counted and logged as a stale episode.
    fn without_new_state(&mut self, cycle: u64, deadline: Nanos) {
        // Stale by age on this host's deadline grid, not by cycle count: catch-up cycles
        // after a late wake-up find no new state, and must not call a state stale that is only
        // microseconds old.
        let max_age = self.model.period.times(i64::from(self.model.stale_periods));
        let age = deadline - self.received_at;
        let missing = self.last_state.is_none() || age >= max_age;
        if !missing {
            return;
        }
        let open_loop = self
            .last_state
            .is_some_and(|last| self.open_loop(last, age));
        if open_loop {
            self.counters.open_loop_cycles += 1;
        } else {
            self.command = Command {
                u: self.model.safe_input,
                status: ControlStatus::STALE_MEASUREMENT,
                ..Command::default()
            };
        }
        match self.last_state {
            None => self.counters.waiting_cycles += 1,
            Some(last) => {
                self.counters.stale_cycles += 1;
                if !self.stale {
                    self.stale = true;
                    self.stale_log.open(StaleEpisode {
                        last_state_seq: last.seq,
                        last_state_stamp: last.stamp,
                        detected_cycle: cycle,
                        detected_at: deadline,
                        recovered_cycle: None,
                        deadline_misses: 0,
                    });
                    self.misses_at_stale = self.counters.deadline_misses;
                }
            }
        }
    }

    /// Sends the command as the input of `cycle` answering `answered`; returns its stamp and
    /// counts a deadline miss when it is later than the next deadline.
    fn publish_input(
        &mut self,
        cycle: u64,
        answered: &Answered,
        deadline: Nanos,
        now: impl Fn() -> Nanos,
    ) -> Nanos {
        let mut input = ControlInput::from_command(&self.command);
        input.session = self.session;
        input.seq = cycle;
        input.state_seq = answered.seq;
        input.t = answered.t;
        input.deadline = deadline;
        input.stamp = now();
        if self.input_tx.send(&input).is_err() {
            self.counters.io_faults += 1;
        }
        if input.stamp > deadline + self.model.period {
            self.counters.deadline_misses += 1;
        }
        input.stamp
    }

    /// Sends the cycle's telemetry; returns ‖e‖ and the funnel radius of the answered state as
    /// the law computed them (the command's tracking; both NaN without a state) for the log.
    fn publish_telemetry(
        &mut self,
        cycle: u64,
        answered: &Answered,
        deadline: Nanos,
        wake: Nanos,
        publish: Nanos,
    ) -> (f64, f64) {
        let tracking = self
            .command
            .tracking
            .filter(|_| answered.seq != NO_SEQ)
            .unwrap_or(Tracking {
                e: Vector::repeat(f64::NAN),
                funnel: f64::NAN,
            });
        let (e, e_norm, funnel) = (tracking.e, tracking.e.norm(), tracking.funnel);
        let mut telemetry = ControllerTelemetry {
            status: self.command.status.0,
            session: self.session,
            seq: cycle,
            state_seq: answered.seq,
            t: answered.t,
            m: M as u32,
            e_norm,
            funnel,
            lateness: wake - deadline,
            compute: publish - wake,
            period: self.previous_wake.map_or(Nanos::ZERO, |p| wake - p),
            deadline_misses: self.counters.deadline_misses,
            stale_cycles: self.counters.stale_cycles,
            rejected: self.inbox.rejected().iter().sum(),
            ..ControllerTelemetry::default()
        };
        telemetry.e[..M].copy_from_slice(e.as_slice());
        for (slot, count) in telemetry
            .rejected_by_reason
            .iter_mut()
            .zip(self.inbox.rejected())
        {
            *slot = u32::try_from(count).unwrap_or(u32::MAX);
        }
        self.law.gains(&mut telemetry.gains);
        if self.telemetry_tx.send(&telemetry).is_err() {
            self.counters.io_faults += 1;
        }
        (e_norm, funnel)
    }

    /// Within the stale grace period (the newest state received `age` ago, stale for fewer
    /// than `stale_grace_periods` periods), writes the law's feedforward for the interval this
    /// cycle's input will be held over into the command and returns true; false after
    /// it, or when the law has no feedforward. The predicted time is the last state's plus
    /// the whole periods since it was received (each state is taken at the deadline that
    /// answers it, `docs/protocol.md`).
    fn open_loop(&mut self, last: StateMsg, age: Nanos) -> bool {
        let period = self.model.period;
        let limit = i64::from(self.model.stale_periods) + i64::from(self.model.stale_grace_periods);
        if age >= period.times(limit) {
            return false;
        }
        let ahead = age.0 as f64 / period.0 as f64;
        let predicted = last.t + period.times(ahead.round() as i64);
        if !self.law.feedforward_at(predicted, &mut self.command) {
            return false;
        }
        self.command.u_fb = Vector::zeros();
        self.command.status.insert(ControlStatus::STALE_MEASUREMENT);
        self.command.status.insert(ControlStatus::OPEN_LOOP);
        true
    }

    /// Counts `n` deadlines the caller's loop skipped because it woke more than a period late.
    pub fn count_skipped_deadlines(&mut self, n: u64) {
        self.counters.deadline_misses += n;
    }

    /// The counters so far.
    pub fn counters(&self) -> Counters {
        Counters {
            rejected: self.inbox.rejected(),
            io_faults: self.counters.io_faults + self.inbox.io_faults(),
            ..self.counters
        }
    }

    /// The per-cycle log.
    pub fn log(&self) -> &CycleLog<N, M> {
        &self.log
    }

    /// The stale-state episodes.
    pub fn stale_log(&self) -> &StaleLog {
        &self.stale_log
    }

    /// True before the first valid state arrived.
    pub fn waiting_for_first_state(&self) -> bool {
        self.last_state.is_none()
    }
}
