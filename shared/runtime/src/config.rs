//! What both real-time processes (controller and plant) agree on: how they run (services,
//! core, scheduling, waiting, output directory), why they could not, and the node they open
//! their ports on.

use std::path::PathBuf;

use funnelrt_model::time::Nanos;
use funnelrt_wire::realtime::{self, WaitMode};
use funnelrt_wire::services::{self, SetupError};

use crate::recording::RecordingError;

/// How one process runs, as far as both processes agree (from the real-time options of both command lines, `funnelrt_shared::process_args`).
#[derive(Clone, Debug, PartialEq)]
pub struct RuntimeConfig {
    /// Service prefix shared by the controller and the plant.
    pub prefix: String,
    /// How to wait for each deadline.
    pub wait: WaitMode,
    /// How long a hybrid wait spins before each deadline; None: the default of the period,
    /// [`realtime::hybrid_spin`].
    pub hybrid_spin: Option<Nanos>,
    /// Core to pin to (None: not pinned).
    pub core: Option<usize>,
    /// Ask for SCHED_FIFO (and mlockall) at this priority; None: stay SCHED_OTHER.
    pub fifo_priority: Option<i32>,
    /// Directory for the process's CSV log and JSON report (None: no files).
    pub out_dir: Option<PathBuf>,
}

impl RuntimeConfig {
    /// How long a hybrid wait of a loop with `period` spins before each deadline: the tuned
    /// value, or [`realtime::hybrid_spin`] of the period.
    pub fn spin(&self, period: Nanos) -> Nanos {
        self.hybrid_spin
            .unwrap_or_else(|| realtime::hybrid_spin(period))
    }

    /// Pins, raises and locks the calling process as configured (before its loop); prints
    /// each warning (what could not be applied) on stderr prefixed by `process`, and returns
    /// them for the report.
    pub fn prepare(&self, process: &str) -> Vec<String> {
        let warnings = realtime::prepare(self.core, self.fifo_priority, self.wait);
        for w in &warnings {
            eprintln!("{process}: warning: {w}");
        }
        warnings
    }
}

/// Why a real-time process could not run.
#[derive(Debug, thiserror::Error)]
pub enum ProcessError {
    /// A port could not be opened.
    #[error(transparent)]
    Setup(#[from] SetupError),
    /// The real-time preparation failed (the termination handler could not be installed).
    #[error(transparent)]
    Realtime(#[from] realtime::RealtimeError),
    /// A log file could not be written.
    #[error(transparent)]
    Output(RecordingError),
}

/// A new node named `node_name`, after removing what dead nodes left behind.
pub fn open_node(node_name: &str) -> Result<services::IpcNode, SetupError> {
    services::cleanup_dead_nodes();
    services::create_node(node_name)
}
