//! The real-time options both process command lines take, declared once and flattened into their
//! command lines (`funnelrt run` passes the same flags to both).

use std::path::PathBuf;

use crate::process::RuntimeConfig;
use crate::realtime::WaitMode;
use crate::services::DEFAULT_PREFIX;
use clap::Args;

/// Services, output directory, core, waiting and scheduling of one process.
#[derive(Args, Debug)]
pub struct ProcessArgs {
    /// Service name prefix shared by the controller and the plant.
    #[arg(long, default_value = DEFAULT_PREFIX)]
    pub services: String,
    /// Output directory for this process's CSV log and JSON report.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Core to pin the process to (OS core id).
    #[arg(long)]
    pub core: Option<usize>,
    /// How to wait for each deadline: sleep, spin or hybrid.
    #[arg(long, default_value = "sleep")]
    pub wait: WaitMode,
    /// SCHED_FIFO priority (1..99), used when permitted.
    #[arg(long, default_value_t = 80)]
    pub priority: i32,
    /// Stay SCHED_OTHER and do not lock memory.
    #[arg(long)]
    pub no_rt: bool,
}

impl ProcessArgs {
    /// The SCHED_FIFO priority to ask for, `None` with `--no-rt`.
    pub fn fifo_priority(&self) -> Option<i32> {
        (!self.no_rt).then_some(self.priority)
    }

    /// The runtime configuration these options say.
    pub fn runtime(&self) -> RuntimeConfig {
        RuntimeConfig {
            prefix: self.services.clone(),
            wait: self.wait,
            core: self.core,
            fifo_priority: self.fifo_priority(),
            out_dir: self.out.clone(),
        }
    }
}
