//! `funnelrt bridge`: the command line of one bridge.

use std::path::PathBuf;

use clap::Args;
use funnelrt_shared::services::DEFAULT_PREFIX;
use funnelrt_shared::time::Nanos;

use crate::session::Endpoints;
use crate::{BridgeConfig, Role};

/// Options of `funnelrt bridge`.
#[derive(Args, Debug, Clone)]
pub struct BridgeArgs {
    /// Which process runs on this host: `controller` (its bridge sends control_input and
    /// telemetry, receives plant_state) or `plant` (the other way round).
    #[arg(long)]
    pub role: Role,
    /// Service prefix of the run on this host (the same on both hosts; also the zenoh key prefix).
    #[arg(long, default_value = DEFAULT_PREFIX)]
    pub services: String,
    /// zenoh endpoint to listen on, e.g. `tcp/0.0.0.0:7447` (repeatable).
    #[arg(long)]
    pub listen: Vec<String>,
    /// zenoh endpoint of the peer bridge to connect to, e.g. `tcp/plant-host:7447` (repeatable;
    /// retried every 50–500 ms until the peer is there). Give `--listen` on one host and
    /// `--connect` on the other; scouting is off.
    #[arg(long)]
    pub connect: Vec<String>,
    /// Interval of the poll for new local samples, µs (1..=1000): the added one-way latency is
    /// up to this, half of it on average.
    #[arg(long, default_value_t = 20, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub poll_us: u32,
    /// Interval of the clock pings to the peer bridge, ms (1..=1000).
    #[arg(long, default_value_t = 10, value_parser = clap::value_parser!(u32).range(1..=1000))]
    pub ping_ms: u32,
    /// Core to pin the bridge's threads to, the poll thread and zenoh's (OS core id): one that
    /// is not the loop's. Needed for `--answer-us`.
    #[arg(long)]
    pub core: Option<usize>,
    /// On the controller's host with `--core`: after publishing a received state, zenoh's
    /// thread waits up to this long, spinning, for the controller's input and sends it at once
    /// (saving the poll thread's wake-up), as long as inputs have been following states that
    /// closely (a state-triggered controller; a time-triggered one answers at its deadline,
    /// later, and is left to the poll thread). 0: never (0..=1000).
    #[arg(long, default_value_t = 100, value_parser = clap::value_parser!(u32).range(0..=1000))]
    pub answer_us: u32,
    /// SCHED_FIFO priority (1..99) of the bridge and zenoh's threads (which receive, publish
    /// locally and answer pings), when permitted: above the loops' default 80, so that a sample
    /// arriving while a loop spins for its deadline is delivered at once (a few µs).
    #[arg(long, default_value_t = 85)]
    pub priority: i32,
    /// SCHED_FIFO priority of the poll thread, which wakes every --poll-us: below the loops'
    /// 80, so that it never delays a deadline (it has work right after its process published,
    /// when that process sleeps).
    #[arg(long, default_value_t = 70)]
    pub poll_priority: i32,
    /// Stay SCHED_OTHER and do not lock memory.
    #[arg(long)]
    pub no_rt: bool,
    /// Directory for bridge-<role>.json.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Stop after this many seconds (default: at SIGINT/SIGTERM).
    #[arg(long)]
    pub max_seconds: Option<f64>,
    /// Write the run's progress to this file at every ping: the plant time t (ns, 8 bytes
    /// little-endian) of the newest plant state this bridge carried, either way. `funnelrt run
    /// --two-hosts` reads it to start its fault windows at a time of the run.
    #[arg(long)]
    pub progress: Option<PathBuf>,
}

impl BridgeArgs {
    /// The configuration these options say.
    pub fn config(&self) -> BridgeConfig {
        BridgeConfig {
            role: self.role,
            prefix: self.services.clone(),
            endpoints: Endpoints {
                listen: self.listen.clone(),
                connect: self.connect.clone(),
            },
            poll: Nanos(i64::from(self.poll_us) * 1_000),
            ping_period: Nanos(i64::from(self.ping_ms) * 1_000_000),
            core: self.core,
            answer_window: Nanos(i64::from(self.answer_us) * 1_000),
            fifo_priority: (!self.no_rt).then_some(self.priority),
            poll_priority: (!self.no_rt).then_some(self.poll_priority),
            out_dir: self.out.clone(),
            max_duration: self.max_seconds.map(Nanos::from_secs_f64),
            progress: self.progress.clone(),
        }
    }
}

/// The zenoh options of `funnelrt controller` and `funnelrt plant` for two real machines: with
/// either, the process starts its host's bridge beside it (`funnelrt bridge`) and ends it at
/// its own end.
#[derive(Args, Debug, Clone, Default)]
pub struct ZenohArgs {
    /// Run on one host of two: start this host's bridge, listening on this zenoh endpoint for
    /// the other host's bridge, e.g. `tcp/0.0.0.0:7447` (repeatable; docs/deployment.md).
    #[arg(long)]
    pub zenoh_listen: Vec<String>,
    /// Run on one host of two: start this host's bridge, connecting to the other host's bridge
    /// at this zenoh endpoint, e.g. `tcp/controller-host:7447` (repeatable).
    #[arg(long)]
    pub zenoh_connect: Vec<String>,
}

impl ZenohArgs {
    /// True when a bridge is asked for.
    pub fn wanted(&self) -> bool {
        !(self.zenoh_listen.is_empty() && self.zenoh_connect.is_empty())
    }
}
