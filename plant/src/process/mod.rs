//! The plant process: integrates the plant in real time and talks to the controller over
//! iceoryx2 (`docs/protocol.md`).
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
//! Faults: no new valid input within `input_timeout` (controller dead or late) → the safe input
//! ([`PlantStatus::SAFE_INPUT`]); a non-finite, out-of-range, wrong-schema or backwards input
//! is rejected and counted, never applied.

mod record;
mod step;

use std::path::{Path, PathBuf};

use funnelrt_shared::msg::{ControlInput, PlantState as StateMsg, PlantStatus};
use funnelrt_shared::realtime::{self, WaitMode};
use funnelrt_shared::recording::{RecordingError, write_recording};
use funnelrt_shared::services::{self, Latest, Sender, SetupError};
use funnelrt_shared::time::Nanos;

pub use record::{PlantLog, PlantRecord, PlantReport};
pub use step::{PlantCounters, PlantLoop, PlantLoopModel};

use crate::Plant;

/// How the plant process runs (from its command line).
#[derive(Clone, Debug, PartialEq)]
pub struct PlantProcessConfig {
    /// Service prefix shared with the controller.
    pub prefix: String,
    /// How to wait for each instant.
    pub wait: WaitMode,
    /// Core to pin to (None: not pinned).
    pub core: Option<usize>,
    /// Ask for SCHED_FIFO (and mlockall) at this priority; None: stay SCHED_OTHER.
    pub fifo_priority: Option<i32>,
    /// Give up when no controller input arrived within this time from the start.
    pub start_timeout: Nanos,
    /// How long before a controller deadline the state is published.
    pub lead: Nanos,
    /// How long after a controller deadline the input is read.
    pub input_delay: Nanos,
    /// Directory for `plant.csv` and `plant.json` (None: no files).
    pub out_dir: Option<PathBuf>,
}

impl PlantProcessConfig {
    /// The default phases for period `period`: state published T/4 before the controller's
    /// deadline, input read T/4 after it (the controller has T/4 for lateness and compute, the
    /// plant T/2 to integrate).
    pub fn default_phases(period: Nanos) -> (Nanos, Nanos) {
        (Nanos(period.0 / 4), Nanos(period.0 / 4))
    }
}

/// Why the plant process could not run.
#[derive(Debug, thiserror::Error)]
pub enum PlantProcessError {
    /// A port could not be opened.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// A setting could not be applied.
    #[error("{0}")]
    Config(String),
    /// A log file could not be written.
    #[error(transparent)]
    Output(RecordingError),
}

/// The plant's ports: state out, input in.
pub type PlantPorts = (Sender<StateMsg>, Latest<ControlInput>);

/// Opens the plant's two ports under `prefix` on a new node, after removing what dead nodes
/// left behind.
pub fn open_ports(
    node_name: &str,
    prefix: &str,
) -> Result<(iceoryx2::node::Node<services::Ipc>, PlantPorts), SetupError> {
    services::cleanup_dead_nodes();
    let node = services::create_node(node_name)?;
    let ports = (
        Sender::<StateMsg>::open(&node, prefix)?,
        Latest::<ControlInput>::open(&node, prefix)?,
    );
    Ok((node, ports))
}

/// Runs `plant` for `steps` hold intervals in real time (publishing steps + 1 states), then
/// writes `plant.csv` and `plant.json` into `config.out_dir` — also when it stops early.
pub fn run<const N: usize, const M: usize, P: Plant<N, M> + ?Sized>(
    plant: &mut P,
    model: PlantLoopModel<M>,
    steps: u64,
    config: &PlantProcessConfig,
) -> Result<PlantReport, PlantProcessError> {
    realtime::install_termination_handler().map_err(PlantProcessError::Config)?;
    let (_node, ports) = open_ports("funnelrt_plant", &config.prefix)?;
    let period = model.period;
    let mut lp = PlantLoop::new(
        model,
        plant,
        ports,
        realtime::session_id(),
        steps as usize + 1,
    );

    let rt_warnings = realtime::prepare(config.core, config.fifo_priority, config.wait);
    for w in &rt_warnings {
        eprintln!("funnelrt-plant: warning: {w}");
    }

    // Wait for the controller (bounded), then align to its deadline grid.
    let give_up = realtime::now() + config.start_timeout;
    let mut first_publish = None;
    while realtime::now() < give_up && !realtime::termination_requested() {
        lp.poll_input(realtime::now());
        if let Some(input) = lp.input() {
            let now = realtime::now();
            let behind = (now - input.deadline).0.max(0);
            let n = behind / period.0 + 2;
            first_publish = Some(input.deadline + period.times(n) - config.lead);
            break;
        }
        realtime::wait_until(realtime::now() + Nanos(1_000_000), WaitMode::Sleep);
    }

    let mut overruns = 0;
    let mut first_safe_after_contact = None;
    let mut had_input = false;
    let mut completed = false;
    let end_reason = match first_publish {
        None if realtime::termination_requested() => "termination signal".to_owned(),
        None => "no controller input arrived within the start timeout".to_owned(),
        Some(first) => {
            let mut p0 = first;
            let mut sessions = lp.counters().sessions;
            let mut reason = "horizon integrated".to_owned();
            for k in 0..=steps {
                let intended = p0 + period.times(k as i64);
                realtime::wait_until(intended, config.wait);
                if realtime::termination_requested() {
                    reason = "termination signal".into();
                    break;
                }
                let published = lp.publish_state(k, realtime::now);
                if published - intended > Nanos(period.0 / 4) {
                    overruns += 1;
                }
                let read_at = intended + config.lead + config.input_delay;
                realtime::wait_until(read_at, config.wait);
                if realtime::termination_requested() {
                    reason = "termination signal".into();
                    break;
                }
                match lp.apply_and_step(published, realtime::now(), k < steps) {
                    Ok(status) => {
                        if status.contains(PlantStatus::SAFE_INPUT) {
                            if had_input && first_safe_after_contact.is_none() {
                                first_safe_after_contact = Some(k);
                            }
                        } else {
                            had_input = true;
                        }
                    }
                    Err(e) => {
                        reason = format!("plant step {k} failed: {e}");
                        break;
                    }
                }
                if k == steps {
                    completed = true;
                }
                // A restarted controller has a grid of its own: re-align to it from the next
                // period on (the simulated time stays on its grid; one wall-clock period
                // stretches).
                if lp.counters().sessions != sessions {
                    sessions = lp.counters().sessions;
                    if let Some(input) = lp.input() {
                        let now = realtime::now();
                        let behind = (now - input.deadline).0.max(0);
                        let mut next =
                            input.deadline + period.times(behind / period.0 + 1) - config.lead;
                        if next <= now {
                            next = next + period;
                        }
                        p0 = next - period.times(k as i64 + 1);
                    }
                }
            }
            reason
        }
    };

    let report = PlantReport::new(
        period,
        lp.counters(),
        overruns,
        first_safe_after_contact,
        completed,
        &end_reason,
        rt_warnings,
    );
    if let Some(dir) = &config.out_dir {
        write_outputs(dir, lp.log(), &report)?;
    }
    Ok(report)
}

/// Writes `plant.csv` and `plant.json` into `dir` (created if missing).
pub fn write_outputs<const N: usize, const M: usize>(
    dir: &Path,
    log: &PlantLog<N, M>,
    report: &PlantReport,
) -> Result<(), PlantProcessError> {
    write_recording(dir, "plant", |mut w| log.write_csv(&mut w), report)
        .map_err(PlantProcessError::Output)
}
