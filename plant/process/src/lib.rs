//! funnelrt plant process: puts a plant of the plant floor (`funnelrt-plant`) behind the wire,
//! integrates it in real time and talks to the controller over iceoryx2 (`docs/protocol.md`).
//!
//! - this module: the loop ([`run`]), its configuration and its timing;
//! - [`cli`]: the `funnelrt plant` command line (a scenario in, the process run);
//! - [`replay`]: a plant that publishes the states of a recorded run in order.
//!
//! Timing. The controller runs on its own absolute grid of deadlines `D_j = start + j·T` and
//! stamps each input with its deadline. The plant waits for the first input, aligns its grid to
//! those deadlines and then, every period k, at absolute times:
//!
//! ```text
//! D_k − lead            publish the measured state k (seq k, t = t0 + k·T)
//! D_k                   the controller wakes, reads state k, publishes u_k
//! D_k + input_delay     read the newest input; integrate [t_k, t_k + T) with it held (ZOH)
//! D_{k+1} − lead        publish state k + 1 …
//! ```
//!
//! So with every deadline met, the input computed from state k is the one held over
//! [t_k, t_k + T), exactly as in `funnelrt simulate`; an input that arrives after
//! `D_k + input_delay` is applied one period later and the period is flagged
//! [`PlantStatus::LATE_INPUT`] (counted, and the reason a real-time run can differ from
//! `simulate`). The plant's simulated clock thus runs `lead + input_delay` behind the wall
//! clock, a fixed offset; it never drifts. When a restarted controller (a new session) is
//! heard, the plant re-aligns to its grid from the next period on.
//!
//! Lock-step (a replay, [`PlantProcessConfig::lock_step`]): instead of its own grid, the plant
//! publishes state k + 1 only after the answer to state k arrived (bounded by a timeout), so a
//! controller that wakes late skips no state and every recorded state is answered, in order.
//!
//! More than its input timeout behind its grid (catching up after a pause), the plant
//! integrates on without publishing: such a state is history, and is counted as superseded
//! instead ([`PlantLoop::supersede_state`]).
//!
//! Faults: no new valid input within `input_timeout` (controller dead or late) → the safe input
//! ([`PlantStatus::SAFE_INPUT`]); a non-finite, out-of-range, wrong-schema or backwards input
//! is rejected and counted, never applied.
#![deny(missing_docs)]

pub mod cli;
mod counters;
mod record;
pub mod replay;
mod step;

use std::path::Path;

use funnelrt_runtime::driver::{Behind, End, Flow, Limits, Pace, Periodic, drive};
use funnelrt_shared::msg::{ControlInput, NO_SEQ, PlantStatus, StateMsg};
use funnelrt_shared::process::{ProcessError, RuntimeConfig, open_node};
use funnelrt_shared::realtime::{self, WaitMode};
use funnelrt_shared::recording::write_recording;
use funnelrt_shared::services::{self, Latest, Sender, SetupError};
use funnelrt_shared::time::Nanos;

pub use counters::PlantCounters;
pub use record::{PlantLog, PlantRecord, PlantReport, read_plant_csv};
pub use step::{PlantLoop, PlantLoopModel};

use funnelrt_plant::Plant;

/// How the plant process runs (from its command line).
#[derive(Clone, Debug, PartialEq)]
pub struct PlantProcessConfig {
    /// Services, core, scheduling, waiting and output directory (`plant.csv`, `plant.json`).
    pub runtime: RuntimeConfig,
    /// Give up when no controller input arrived within this time from the start.
    pub start_timeout: Nanos,
    /// How long before a controller deadline the state is published.
    pub lead: Nanos,
    /// How long after a controller deadline the input is read.
    pub input_delay: Nanos,
    /// A fault injected on purpose: periods whose state is not published.
    pub stall: Option<Stall>,
    /// Lock-step: publish the next state only once the answer to the last one arrived, giving
    /// up after this long without it (the replay's mode); `None`: the real-time grid.
    pub lock_step: Option<Nanos>,
}

/// A stall of the plant's publishing, injected to test the controller's stale-state handling:
/// for `periods` periods from period `first` the plant integrates on (the physics goes on,
/// with the newest input held) but publishes no state, as a lost sensor link would.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Stall {
    /// The first period (state index) not published.
    pub first: u64,
    /// How many consecutive periods are not published.
    pub periods: u64,
}

impl Stall {
    /// True when the state of period `k` is withheld.
    pub fn withholds(&self, k: u64) -> bool {
        k >= self.first && k - self.first < self.periods
    }
}

/// The default phase as a divisor of the period, 4: a quarter period. The state is
/// published T/4 before the controller's deadline and the input read T/4 after it.
pub const DEFAULT_PHASE_DIVISOR: i64 = 4;

impl PlantProcessConfig {
    /// The default phases for period `period`: state published T/4 before the controller's
    /// deadline, input read T/4 after it (the controller has T/4 for lateness and compute, the
    /// plant T/2 to integrate).
    pub fn default_phases(period: Nanos) -> (Nanos, Nanos) {
        let quarter = Nanos(period.0 / DEFAULT_PHASE_DIVISOR);
        (quarter, quarter)
    }
}

/// The plant's ports: state out, input in.
pub type PlantPorts = (Sender<StateMsg>, Latest<ControlInput>);

/// Opens the plant's two ports under `prefix` on a new node, after removing what dead nodes
/// left behind.
pub fn open_ports(
    node_name: &str,
    prefix: &str,
) -> Result<(iceoryx2::node::Node<services::Ipc>, PlantPorts), SetupError> {
    let node = open_node(node_name)?;
    let ports = (
        Sender::<StateMsg>::open(&node, prefix)?,
        Latest::<ControlInput>::open(&node, prefix)?,
    );
    Ok((node, ports))
}

/// Runs `plant` for `steps` hold intervals in real time (publishing steps + 1 states), then
/// writes `plant.csv` and `plant.json` into `config.runtime.out_dir` — also when it stops early.
pub fn run<const N: usize, const M: usize, P: Plant<N, M> + ?Sized>(
    plant: &mut P,
    model: PlantLoopModel<M>,
    steps: u64,
    config: &PlantProcessConfig,
) -> Result<PlantReport, ProcessError> {
    realtime::install_termination_handler()?;
    let (_node, ports) = open_ports("funnelrt_plant", &config.runtime.prefix)?;
    let period = model.period;
    let mut lp = PlantLoop::new(
        model,
        plant,
        ports,
        realtime::session_id(),
        steps as usize + 1,
    );
    let rt_warnings = config.runtime.prepare("funnelrt-plant");

    let mut periods = Periods::default();
    let end_reason = match wait_for_controller(&mut lp, config) {
        None if realtime::termination_requested() => "termination signal".to_owned(),
        None => "no controller input arrived within the start timeout".to_owned(),
        Some(first) => match config.lock_step {
            Some(timeout) => run_lock_step(&mut lp, config, steps, first, timeout, &mut periods),
            None => run_periods(&mut lp, config, steps, first, &mut periods),
        },
    };

    let report = PlantReport::new(
        period,
        &lp.counters(),
        periods.overruns,
        periods.first_safe_after_contact,
        periods.completed,
        &end_reason,
        rt_warnings,
    );
    if let Some(dir) = &config.runtime.out_dir {
        write_outputs(dir, lp.log(), &report)?;
    }
    Ok(report)
}

/// The first time on the controller's deadline grid `deadline + j·period` that is at least
/// `ahead` periods past the period `now` falls in (`now` before `deadline` counts as in the
/// first period).
fn grid_after(deadline: Nanos, now: Nanos, period: Nanos, ahead: i64) -> Nanos {
    let behind = (now - deadline).0.max(0);
    deadline + period.times(behind / period.0 + ahead)
}

/// How often the plant looks for the controller's first input.
const FIRST_INPUT_POLL: Nanos = Nanos(1_000_000);

/// Waits (bounded by the start timeout, and by a termination signal) for the controller's
/// first input; the time to publish state 0, aligned to its deadline grid, or `None`.
fn wait_for_controller<const N: usize, const M: usize, P: Plant<N, M> + ?Sized>(
    lp: &mut PlantLoop<'_, N, M, P>,
    config: &PlantProcessConfig,
) -> Option<Nanos> {
    let pace = Pace {
        period: FIRST_INPUT_POLL,
        wait: WaitMode::Sleep,
        spin: Nanos(0),
        behind: Behind::Skip,
    };
    let limits = Limits {
        cycles: None,
        duration: Some(config.start_timeout),
    };
    let mut first_input = FirstInput {
        lp,
        lead: config.lead,
    };
    match drive(&mut first_input, realtime::now(), &pace, &limits).end {
        End::Stopped(first) => Some(first),
        End::Signal | End::CycleLimit | End::TimeLimit => None,
    }
}

/// The wait for the controller's first input, as the driver runs it: one look into the inbox
/// per poll period; it stops with the time to publish state 0.
struct FirstInput<'a, 'p, const N: usize, const M: usize, P: Plant<N, M> + ?Sized> {
    lp: &'a mut PlantLoop<'p, N, M, P>,
    lead: Nanos,
}

impl<const N: usize, const M: usize, P: Plant<N, M> + ?Sized> Periodic
    for FirstInput<'_, '_, N, M, P>
{
    type Stop = Nanos;

    fn cycle(&mut self, _k: u64, _deadline: Nanos, _wake: Nanos) -> Flow<Nanos> {
        self.lp.poll_input(realtime::now());
        match self.lp.input() {
            Some(input) => {
                let period = self.lp.period();
                Flow::Stop(grid_after(input.deadline, realtime::now(), period, 2) - self.lead)
            }
            None => Flow::Next,
        }
    }
}

/// What the periods of a plant run counted.
#[derive(Default)]
struct Periods {
    /// Publications later than the lead after their intended time (after the controller's
    /// deadline).
    overruns: u64,
    /// The first period on the safe input after the controller had been heard.
    first_safe_after_contact: Option<u64>,
    /// The last period (state at the horizon's end) was reached.
    completed: bool,
}

/// Runs the periods 0..=steps from the first publication time `first` (re-aligning to a
/// restarted controller's grid); the end reason.
fn run_periods<const N: usize, const M: usize, P: Plant<N, M> + ?Sized>(
    lp: &mut PlantLoop<'_, N, M, P>,
    config: &PlantProcessConfig,
    steps: u64,
    first: Nanos,
    periods: &mut Periods,
) -> String {
    let period = lp.period();
    let pace = Pace {
        period,
        wait: config.runtime.wait,
        spin: config.runtime.spin(period),
        behind: Behind::CatchUp,
    };
    let limits = Limits {
        cycles: Some(steps + 1),
        duration: None,
    };
    let sessions = lp.counters().sessions;
    let mut on_grid = OnGrid {
        lp,
        config,
        pace,
        steps,
        periods,
        had_input: false,
        sessions,
    };
    match drive(&mut on_grid, first, &pace, &limits).end {
        End::Signal => "termination signal".into(),
        End::CycleLimit => "horizon integrated".into(),
        End::TimeLimit => unreachable!("the plant's periods have no time limit"),
        End::Stopped(reason) => reason,
    }
}

/// The plant's periods on the real-time grid, as the driver runs them: period k publishes
/// state k at its deadline (the intended time), reads the input `lead + input_delay` later and
/// integrates the period with it. Late periods are caught up, none skipped: every period of the
/// horizon is integrated.
struct OnGrid<'a, 'p, 'r, const N: usize, const M: usize, P: Plant<N, M> + ?Sized> {
    lp: &'a mut PlantLoop<'p, N, M, P>,
    config: &'a PlantProcessConfig,
    pace: Pace,
    steps: u64,
    periods: &'r mut Periods,
    /// An input of the controller was applied.
    had_input: bool,
    /// The controller sessions heard so far (a new one moves the grid).
    sessions: u64,
}

impl<const N: usize, const M: usize, P: Plant<N, M> + ?Sized> Periodic
    for OnGrid<'_, '_, '_, N, M, P>
{
    type Stop = String;

    fn cycle(&mut self, k: u64, intended: Nanos, _wake: Nanos) -> Flow<String> {
        let (lp, config, steps) = (&mut *self.lp, self.config, self.steps);
        let (wait, spin, period) = (self.pace.wait, self.pace.spin, self.pace.period);
        if config.stall.is_some_and(|s| s.withholds(k)) {
            realtime::wait_until(intended + config.lead + config.input_delay, wait, spin);
            return match lp.apply_and_step(intended, realtime::now(), k < steps) {
                Ok(_) => Flow::Next,
                Err(e) => Flow::Stop(format!("plant step {k} failed: {e}")),
            };
        }
        // More than the input timeout behind the grid (a catch-up after a pause, not a late
        // wake-up): the state is history, superseded by later ones already due. It is
        // integrated on but not published, so that the controller never plans on a past the
        // plant has left (catching up 1000 periods after a 1 s pause, the states streamed in
        // over many controller cycles, each taken as a resume and answered late: the loop was
        // lost, `docs/faults.md` §5). Within the timeout the states are published as before,
        // so that feedback goes on through the load's short hold-offs. The last state is always
        // published.
        if k < steps && superseded(intended, realtime::now(), lp.input_timeout()) {
            lp.supersede_state(k);
            return match lp.apply_and_step(intended, realtime::now(), true) {
                Ok(_) => Flow::Next,
                Err(e) => Flow::Stop(format!("plant step {k} failed: {e}")),
            };
        }
        let published = lp.publish_state(k, realtime::now);
        if published - intended > config.lead {
            self.periods.overruns += 1;
        }
        realtime::wait_until(intended + config.lead + config.input_delay, wait, spin);
        if realtime::termination_requested() {
            return Flow::Stop("termination signal".into());
        }
        match lp.apply_and_step(published, realtime::now(), k < steps) {
            Ok(status) if status.contains(PlantStatus::SAFE_INPUT) => {
                if self.had_input && self.periods.first_safe_after_contact.is_none() {
                    self.periods.first_safe_after_contact = Some(k);
                }
            }
            Ok(_) => self.had_input = true,
            Err(e) => return Flow::Stop(format!("plant step {k} failed: {e}")),
        }
        if k == steps {
            self.periods.completed = true;
        }
        // A restarted controller has a grid of its own: re-align to it from the next period on
        // (the simulated time stays on its grid; one wall-clock period stretches).
        if lp.counters().sessions != self.sessions {
            self.sessions = lp.counters().sessions;
            if let Some(input) = lp.input() {
                let now = realtime::now();
                let mut next = grid_after(input.deadline, now, period, 1) - config.lead;
                if next <= now {
                    next = next + period;
                }
                return Flow::MoveTo(next);
            }
        }
        Flow::Next
    }
}

/// Whether the state due for publication at `intended` is superseded at `now`: the plant is
/// more than `timeout` (its input timeout) behind, so it is catching up, and this state is
/// history.
fn superseded(intended: Nanos, now: Nanos, timeout: Nanos) -> bool {
    now > intended + timeout
}

/// How often the lock-step loop looks for the answer to its state.
const LOCK_STEP_POLL: Nanos = Nanos(50_000);

/// Whether `input` ends the lock-step wait for the answer to state `k`, published at
/// `published`: it answers k, or it answers no state (the controller's stale output) and was
/// computed at a deadline after the publication, when the controller could read state k. The
/// input is latest value: a controller that answered k and then called its state stale (this
/// process held off by machine load for longer than the controller's stale limit) has already
/// replaced the answer by its stale output, and waiting on for the answer would end the run.
/// That output is what the controller commands now, and the plant applies it (the period is
/// recorded with the controller's status bits, so the run says so).
fn answers(input: &ControlInput, k: u64, published: Nanos) -> bool {
    input.state_seq == k || (input.state_seq == NO_SEQ && input.deadline > published)
}

/// Runs the periods 0..=steps in lock-step from the first publication time `first`: state k + 1
/// is published as soon as the answer to state k arrived ([`answers`]); no answer within
/// `timeout` ends the run, saying so. The end reason.
fn run_lock_step<const N: usize, const M: usize, P: Plant<N, M> + ?Sized>(
    lp: &mut PlantLoop<'_, N, M, P>,
    config: &PlantProcessConfig,
    steps: u64,
    first: Nanos,
    timeout: Nanos,
    periods: &mut Periods,
) -> String {
    // Back to back after `first`: each period waits for its answer itself.
    let pace = Pace {
        period: Nanos(0),
        wait: config.runtime.wait,
        spin: config.runtime.spin(lp.period()),
        behind: Behind::CatchUp,
    };
    let limits = Limits {
        cycles: Some(steps + 1),
        duration: None,
    };
    let mut lock_step = LockStep {
        lp,
        steps,
        timeout,
        periods,
    };
    match drive(&mut lock_step, first, &pace, &limits).end {
        End::Signal => "termination signal".into(),
        End::CycleLimit => "horizon replayed in lock-step".into(),
        End::TimeLimit => unreachable!("the lock-step periods have no time limit"),
        End::Stopped(reason) => reason,
    }
}

/// The plant's periods in lock-step, as the driver runs them (back to back): period k publishes
/// state k, waits for its answer (bounded by `timeout`) and integrates the period with it.
struct LockStep<'a, 'p, const N: usize, const M: usize, P: Plant<N, M> + ?Sized> {
    lp: &'a mut PlantLoop<'p, N, M, P>,
    steps: u64,
    timeout: Nanos,
    periods: &'a mut Periods,
}

impl<const N: usize, const M: usize, P: Plant<N, M> + ?Sized> Periodic
    for LockStep<'_, '_, N, M, P>
{
    type Stop = String;

    fn cycle(&mut self, k: u64, _deadline: Nanos, _wake: Nanos) -> Flow<String> {
        let lp = &mut *self.lp;
        let published = lp.publish_state(k, realtime::now);
        let give_up = published + self.timeout;
        loop {
            let now = realtime::now();
            lp.poll_input(now);
            if lp.input().is_some_and(|i| answers(i, k, published)) {
                break;
            }
            if now >= give_up || realtime::termination_requested() {
                return Flow::Stop(format!(
                    "lock-step: no answer to state {k} within {:.3} s",
                    self.timeout.0 as f64 * 1e-9
                ));
            }
            realtime::wait_until(now + LOCK_STEP_POLL, WaitMode::Sleep, Nanos(0));
        }
        if let Err(e) = lp.apply_and_step(published, realtime::now(), k < self.steps) {
            return Flow::Stop(format!("plant step {k} failed: {e}"));
        }
        if k == self.steps {
            self.periods.completed = true;
        }
        Flow::Next
    }
}

/// Writes `plant.csv` and `plant.json` into `dir` (created if missing).
pub fn write_outputs<const N: usize, const M: usize>(
    dir: &Path,
    log: &PlantLog<N, M>,
    report: &PlantReport,
) -> Result<(), ProcessError> {
    write_recording(dir, "plant", |mut w| log.write_csv(&mut w), report)
        .map_err(ProcessError::Output)
}

#[cfg(test)]
mod tests {
    use super::*;
    use funnelrt_shared::signals::Command;

    fn input(state_seq: u64, deadline: i64) -> ControlInput {
        let mut msg = ControlInput::from_command(&Command::<2>::default());
        msg.state_seq = state_seq;
        msg.deadline = Nanos(deadline);
        msg
    }

    #[test]
    fn a_state_is_superseded_once_the_plant_is_more_than_its_input_timeout_behind() {
        let timeout = Nanos(5_000_000);
        let intended = Nanos(5_000_000);
        // On time, or late by up to the timeout (the load's short hold-offs): published.
        assert!(!superseded(intended, intended, timeout));
        assert!(!superseded(intended, Nanos(10_000_000), timeout));
        // Further behind: catching up, this state is history.
        assert!(superseded(intended, Nanos(10_000_001), timeout));
        assert!(superseded(intended, Nanos(1_005_000_000), timeout));
    }

    #[test]
    fn the_lock_step_wait_ends_on_the_answer_or_on_a_stale_output_computed_after_the_state() {
        let published = Nanos(1_000_000);
        // The answer to state 7, whenever computed.
        assert!(answers(&input(7, 0), 7, published));
        // The answer to the previous state: wait on.
        assert!(!answers(&input(6, 2_000_000), 7, published));
        // No state answered, computed before state 7 was there (the controller waiting for
        // its first state, or stale on state 6): wait on.
        assert!(!answers(&input(NO_SEQ, 1_000_000), 7, published));
        assert!(!answers(&input(NO_SEQ, 999_999), 7, published));
        // No state answered, computed after: the controller saw state 7, answered it and has
        // gone stale since; its answer is gone from the latest-value inbox.
        assert!(answers(&input(NO_SEQ, 1_000_001), 7, published));
    }
}
