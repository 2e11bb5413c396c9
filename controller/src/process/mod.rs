//! The fixed-rate controller process: wakes at absolute deadlines `start + k·T`, reads the
//! newest plant state over iceoryx2, runs the law, publishes the input and telemetry.
//!
//! Set up, then loop (`CONTRIBUTING.md` §3): the law, the ports and the logs are built and
//! preallocated first, then the process is pinned, raised to SCHED_FIFO and locked in memory,
//! and only then enters the loop, whose body ([`ControllerLoop::cycle`]) allocates nothing. The
//! loop ends when a state at the horizon's end was answered, at the cycle limit, when no state
//! ever arrived within the first-state timeout, or on SIGINT/SIGTERM; the logs are written
//! after it in every case.
//!
//! Faults have defined outcomes: a stale state (no new valid state for more than
//! `stale_periods` periods) makes the controller record a stale episode and command the
//! feedforward alone at the predicted time for `stale_grace_periods` periods, then the safe
//! input with the feedback off (before the first state: the safe input); a non-finite, out-of-range, wrong-schema or backwards state is
//! rejected and counted, never passed to the law.

mod counters;
mod cycle;
mod record;

use std::path::Path;

use funnelrt_runtime::driver::{Behind, End, Flow, Limits, Pace, Periodic, drive};
use funnelrt_shared::msg::{ControlInput, ControllerTelemetry, StateMsg};
use funnelrt_shared::process::ProcessError;
use funnelrt_shared::process::{RuntimeConfig, open_node};
use funnelrt_shared::realtime;
use funnelrt_shared::recording::write_recording;
use funnelrt_shared::services::{self, Latest, Sender, SetupError};
use funnelrt_shared::time::Nanos;

pub use counters::Counters;
pub use cycle::{ControllerLoop, CycleOutcome, LoopModel};
pub use record::{ControllerReport, CycleLog, CycleRecord, StaleEpisode, StaleLog};

use crate::ControlLaw;

/// How the controller process runs (from its command line).
#[derive(Clone, Debug, PartialEq)]
pub struct ProcessConfig {
    /// Services, core, scheduling, waiting and output directory (`controller.csv`,
    /// `controller.json`).
    pub runtime: RuntimeConfig,
    /// Upper bound on the cycles run (the log is preallocated for it).
    pub max_cycles: u64,
    /// Give up when no state arrived within this many cycles from the start.
    pub first_state_timeout_cycles: u64,
}

/// The controller's ports: state in, input out, telemetry out.
pub type ControllerPorts = (
    Latest<StateMsg>,
    Sender<ControlInput>,
    Sender<ControllerTelemetry>,
);

/// Opens the controller's three ports under `prefix` on a new node named `node_name`, after
/// removing what dead nodes left behind.
pub fn open_ports(
    node_name: &str,
    prefix: &str,
) -> Result<(iceoryx2::node::Node<services::Ipc>, ControllerPorts), SetupError> {
    let node = open_node(node_name)?;
    let ports = (
        Latest::<StateMsg>::open(&node, prefix)?,
        Sender::<ControlInput>::open(&node, prefix)?,
        Sender::<ControllerTelemetry>::open(&node, prefix)?,
    );
    Ok((node, ports))
}

/// Runs the controller process loop with `law` until it completes or is stopped, then writes
/// `controller.csv` and `controller.json` into `config.out_dir`.
pub fn run<const N: usize, const M: usize, L: ControlLaw<N, M> + ?Sized>(
    model: LoopModel<M>,
    law: &mut L,
    config: &ProcessConfig,
) -> Result<ControllerReport, ProcessError> {
    realtime::install_termination_handler()?;
    let (_node, ports) = open_ports("funnelrt_controller", &config.runtime.prefix)?;
    let period = model.period;
    let mut lp = ControllerLoop::new(
        model,
        law,
        ports,
        realtime::session_id(),
        config.max_cycles as usize,
    );

    let rt_warnings = config.runtime.prepare("funnelrt-controller");

    let pace = Pace {
        period,
        wait: config.runtime.wait,
        spin: config.runtime.spin(period),
        behind: Behind::Skip,
    };
    let limits = Limits {
        cycles: Some(config.max_cycles),
        duration: None,
    };
    let mut driven = Driven {
        lp: &mut lp,
        first_state_timeout_cycles: config.first_state_timeout_cycles,
    };
    let ran = drive(&mut driven, realtime::now() + period, &pace, &limits);
    let completed = ran.end == End::Stopped(Ending::HorizonAnswered);
    let end_reason = match ran.end {
        End::Signal => "termination signal",
        End::CycleLimit => "cycle limit reached",
        End::TimeLimit => unreachable!("the controller's loop has no time limit"),
        End::Stopped(Ending::HorizonAnswered) => "horizon end answered",
        End::Stopped(Ending::NoFirstState) => {
            "no plant state arrived within the first-state timeout"
        }
    };

    let mut report = ControllerReport::new(
        period,
        &lp.counters(),
        lp.log().dropped(),
        lp.stale_log(),
        completed,
        end_reason,
        rt_warnings,
    );
    report.certificate = lp.law().certificate();
    report.first_breach = lp.law().first_breach();
    if let Some(dir) = &config.runtime.out_dir {
        write_outputs(dir, lp.log(), &report)?;
    }
    Ok(report)
}

/// Why the controller's loop ended on its own.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Ending {
    /// A state at the horizon's end was answered.
    HorizonAnswered,
    /// No state arrived within the first-state timeout.
    NoFirstState,
}

/// The controller's loop as the driver runs it: one [`ControllerLoop::cycle`] per deadline,
/// skipped deadlines counted as misses.
struct Driven<'a, 'l, const N: usize, const M: usize, L: ControlLaw<N, M> + ?Sized> {
    lp: &'a mut ControllerLoop<'l, N, M, L>,
    first_state_timeout_cycles: u64,
}

impl<const N: usize, const M: usize, L: ControlLaw<N, M> + ?Sized> Periodic
    for Driven<'_, '_, N, M, L>
{
    type Stop = Ending;

    fn stop_before(&self, cycles: u64) -> Option<Ending> {
        (self.lp.waiting_for_first_state() && cycles >= self.first_state_timeout_cycles)
            .then_some(Ending::NoFirstState)
    }

    fn cycle(&mut self, _k: u64, deadline: Nanos, wake: Nanos) -> Flow<Ending> {
        if self.lp.cycle(deadline, wake, realtime::now).done {
            Flow::Stop(Ending::HorizonAnswered)
        } else {
            Flow::Next
        }
    }

    fn skipped(&mut self, n: u64) {
        self.lp.count_skipped_deadlines(n);
    }
}

/// Writes `controller.csv` and `controller.json` into `dir` (created if missing).
pub fn write_outputs<const N: usize, const M: usize>(
    dir: &Path,
    log: &CycleLog<N, M>,
    report: &ControllerReport,
) -> Result<(), ProcessError> {
    write_recording(dir, "controller", |mut w| log.write_csv(&mut w), report)
        .map_err(ProcessError::Output)
}

/// The cycle budget for a run of `horizon` seconds at `period`, with `slack_s` extra seconds.
pub fn cycles_for(horizon_s: f64, period: Nanos, slack_s: f64) -> u64 {
    ((horizon_s + slack_s) / period.as_secs_f64()).ceil() as u64 + 1
}
