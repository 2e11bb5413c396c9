//! The real-time options both process command lines take, declared once and flattened into their
//! command lines (`funnelrt run` passes the same flags to both).

use std::path::PathBuf;

use crate::process::RuntimeConfig;
use crate::realtime::{HYBRID_SPIN_MAX_SHARE, WaitMode};
use crate::services::DEFAULT_PREFIX;
use crate::time::Nanos;
use clap::Args;

/// A `--spin-us` outside 0 to [`HYBRID_SPIN_MAX_SHARE`] of the period: a spin that long would
/// leave the other process on the core too little of each period.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error(
    "--spin-us {spin_us}: allowed 0 to {most_us} (µs, {share:.0} % of the period {period_us} µs)",
    share = HYBRID_SPIN_MAX_SHARE * 100.0
)]
pub struct SpinOutOfRange {
    /// The spin asked for (µs).
    pub spin_us: f64,
    /// The longest spin allowed at this period (µs).
    pub most_us: f64,
    /// The loop's period (µs).
    pub period_us: f64,
}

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
    /// With --wait hybrid: spin this many µs before each deadline instead of min(80 µs, T/10)
    /// (0 to 40 % of the period T; the 10 kHz mode of docs/benchmarks.md tunes it).
    #[arg(long)]
    pub spin_us: Option<f64>,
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

    /// The runtime configuration these options say for a loop with `period`; an error naming
    /// `--spin-us` and its allowed range when the spin is out of it.
    pub fn runtime(&self, period: Nanos) -> Result<RuntimeConfig, SpinOutOfRange> {
        let hybrid_spin = match self.spin_us {
            None => None,
            Some(us) => {
                let period_us = period.0 as f64 * 1e-3;
                let most_us = period_us * HYBRID_SPIN_MAX_SHARE;
                if !(0.0..=most_us).contains(&us) {
                    return Err(SpinOutOfRange {
                        spin_us: us,
                        most_us,
                        period_us,
                    });
                }
                Some(Nanos((us * 1e3).round() as i64))
            }
        };
        Ok(RuntimeConfig {
            prefix: self.services.clone(),
            wait: self.wait,
            hybrid_spin,
            core: self.core,
            fifo_priority: self.fifo_priority(),
            out_dir: self.out.clone(),
        })
    }
}
