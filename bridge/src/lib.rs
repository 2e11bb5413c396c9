//! The two-host mode of funnelrt: a bridge per host carries the run's three iceoryx2 services
//! (`docs/protocol.md`) across the network over zenoh, so that the controller and the plant run
//! on two machines (or two network namespaces) that share neither memory nor a clock.
//!
//! One bridge runs beside each process, in its iceoryx2 instance: the controller's bridge sends
//! `control_input` and `telemetry` and receives `plant_state`; the plant's bridge the other way
//! round. Out: a poll thread takes each new local sample every poll interval ([`forward`]); on
//! the controller's host, pinned, the state's zenoh callback also puts an input that follows at
//! once ([`answer`]). In:
//! a zenoh callback subscriber checks each frame ([`wire`]), translates its times into the local
//! clock ([`clock`], estimated by ping-pong over the same link, [`sync`]) and publishes it into
//! the local service at once. The processes themselves are unchanged: on each host they see
//! the same services as on one host, with times on their own clock.
#![deny(missing_docs)]

pub mod answer;
pub mod cli;
pub mod clock;
pub mod forward;
pub mod progress;
pub mod relink;
pub mod report;
pub mod session;
pub mod sync;
pub mod wire;

use std::path::PathBuf;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use funnelrt_runtime::driver::{Behind, End, Flow, Limits, Pace, Periodic, drive};
use funnelrt_shared::console::say_line;
use funnelrt_shared::msg::{ControlInput, ControllerTelemetry, StateMsg};
use funnelrt_shared::realtime::{self, WaitMode};
use funnelrt_shared::services::{self, Channel, IpcThreadsafe};
use funnelrt_shared::time::Nanos;

use answer::Answer;
use clock::ClockEstimate;
use forward::{ChannelStats, Outgoing};
use report::{BridgeReport, ChannelReport, ClockReport};
use session::Endpoints;
use wire::FrameReject;

/// Which process runs on the bridge's host.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Role {
    /// The controller's host: sends the input and telemetry, receives the state.
    Controller,
    /// The plant's host: sends the state, receives the input and telemetry.
    Plant,
}

impl Role {
    /// `controller` or `plant`.
    pub fn name(self) -> &'static str {
        match self {
            Role::Controller => "controller",
            Role::Plant => "plant",
        }
    }

    /// The role of the bridge on the other host.
    pub fn peer(self) -> Role {
        match self {
            Role::Controller => Role::Plant,
            Role::Plant => Role::Controller,
        }
    }

    /// The channels this role's host writes (and its bridge sends).
    pub fn outgoing(self) -> &'static [Channel] {
        match self {
            Role::Controller => &[Channel::ControlInput, Channel::Telemetry],
            Role::Plant => &[Channel::PlantState],
        }
    }

    /// The channels the peer writes (and this bridge publishes locally).
    pub fn incoming(self) -> &'static [Channel] {
        self.peer().outgoing()
    }
}

/// How a bridge runs.
#[derive(Clone, Debug, PartialEq)]
pub struct BridgeConfig {
    /// Which process is on this host.
    pub role: Role,
    /// The run's service prefix (also the zenoh key prefix).
    pub prefix: String,
    /// zenoh endpoints.
    pub endpoints: Endpoints,
    /// Interval of the outgoing poll.
    pub poll: Nanos,
    /// Interval of the clock pings.
    pub ping_period: Nanos,
    /// Core of all the bridge's threads, the poll thread's and zenoh's (None: not pinned).
    pub core: Option<usize>,
    /// On the controller's host, pinned: how long the state's zenoh callback waits for the
    /// input that answers it ([`answer`]; zero: not at all).
    pub answer_window: Nanos,
    /// SCHED_FIFO priority of the whole bridge (zenoh's threads inherit it), None: SCHED_OTHER.
    pub fifo_priority: Option<i32>,
    /// SCHED_FIFO priority of the poll thread (None: as the process).
    pub poll_priority: Option<i32>,
    /// Directory for `bridge-<role>.json` (None: no file).
    pub out_dir: Option<PathBuf>,
    /// Stop after this long (None: at SIGINT/SIGTERM only).
    pub max_duration: Option<Nanos>,
    /// File the run's progress is written to at every ping (None: not written): the plant
    /// time of the newest state carried ([`progress`]), for a launcher that times its faults by
    /// the run's own clock.
    pub progress: Option<PathBuf>,
}

/// Why a bridge could not run.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// An iceoryx2 port or a zenoh declaration failed.
    #[error(transparent)]
    Setup(#[from] services::SetupError),
    /// The zenoh session could not be opened.
    #[error(transparent)]
    Session(#[from] session::SessionError),
    /// Anything else (signal handler, thread, report file).
    #[error("{0}")]
    Other(String),
}

/// Exchanges kept for the report: an hour of pings every 10 ms.
const EXCHANGES_KEPT: usize = 360_000;

/// The counters of the three channels, indexed by [`channel_index`].
type AllStats = [Arc<ChannelStats>; 3];

fn channel_index(c: Channel) -> usize {
    match c {
        Channel::PlantState => 0,
        Channel::ControlInput => 1,
        Channel::Telemetry => 2,
    }
}

/// Runs the bridge until SIGINT/SIGTERM or its time limit; writes `bridge-<role>.json`.
pub fn run(config: &BridgeConfig) -> Result<BridgeReport, BridgeError> {
    realtime::install_termination_handler().map_err(|e| BridgeError::Other(e.to_string()))?;
    // Before zenoh starts its threads, so that they inherit SCHED_FIFO.
    let rt_warnings = match config.fifo_priority {
        Some(p) => realtime::elevate(p, WaitMode::Sleep).warnings,
        None => Vec::new(),
    };
    for w in &rt_warnings {
        say_line(&format!(
            "funnelrt bridge ({}): warning: {w}",
            config.role.name()
        ));
    }
    // Also before zenoh starts its threads, so that they inherit the core.
    let pinned = match config.core.map(realtime::pin_to_core) {
        Some(Err(e)) => {
            say_line(&format!(
                "funnelrt bridge ({}): warning: not pinned: {e}",
                config.role.name()
            ));
            false
        }
        Some(Ok(())) => true,
        None => false,
    };
    services::cleanup_dead_nodes();
    let session = session::open(&config.endpoints)?;
    let clock = Arc::new(ClockEstimate::new(EXCHANGES_KEPT));
    let stats: AllStats = Default::default();

    let node = services::create_node_of::<IpcThreadsafe>(&format!(
        "funnelrt_bridge_{}_in",
        config.role.name()
    ))?;
    let answer = (config.role == Role::Controller && pinned && config.answer_window.0 > 0)
        .then(|| {
            let s = stats[channel_index(Channel::ControlInput)].clone();
            Outgoing::open(&node, &session, &config.prefix, s)
                .map(|input| Arc::new(Answer::new(Arc::new(input), config.answer_window)))
        })
        .transpose()?;
    let mut subscribers = Vec::new();
    for &c in config.role.incoming() {
        let (clock, s) = (clock.clone(), stats[channel_index(c)].clone());
        let (n, z, p) = (&node, &session, config.prefix.as_str());
        subscribers.push(match c {
            Channel::PlantState => {
                let answer = answer.clone();
                let then = move || {
                    if let Some(a) = &answer {
                        a.after_state();
                    }
                };
                forward::subscribe::<StateMsg>(n, z, p, clock, s, then)?
            }
            Channel::ControlInput => forward::subscribe::<ControlInput>(n, z, p, clock, s, || {})?,
            Channel::Telemetry => {
                forward::subscribe::<ControllerTelemetry>(n, z, p, clock, s, || {})?
            }
        });
    }
    let sync = sync::ClockSync::declare(&session, &config.prefix, config.role, clock.clone())?;

    let stop = Arc::new(AtomicBool::new(false));
    let poller = spawn_poller(config, &session, &stats, answer, stop.clone())?;

    let progress = config
        .progress
        .as_deref()
        .map(progress::Writer::create)
        .transpose()
        .map_err(BridgeError::Other)?;
    let relinker = spawn_relink(config, sync.heard(), stop.clone())?;
    let end_reason = ping_until_done(config, &sync, &stats, progress.as_ref(), &poller);
    stop.store(true, Ordering::Release);
    let poll_result = poller
        .join()
        .map_err(|_| BridgeError::Other("the poll thread panicked".into()))?;
    let link_resets = relinker
        .join()
        .map_err(|_| BridgeError::Other("the relink thread panicked".into()))?;
    drop(subscribers);
    let report = BridgeReport {
        role: config.role.name().into(),
        services: config.prefix.clone(),
        listen: config.endpoints.listen.clone(),
        connect: config.endpoints.connect.clone(),
        poll_us: config.poll.0 as f64 / 1e3,
        channels: channel_reports(config.role, &stats),
        clock: ClockReport::of(&clock.exchanges(), clock::WINDOW, config.ping_period.0),
        link_resets,
        end_reason: match poll_result {
            Ok(()) => end_reason,
            Err(e) => format!("{end_reason}: {e}"),
        },
        rt_warnings,
    };
    if let Some(dir) = &config.out_dir {
        write_report(dir, config.role, &report)?;
    }
    Ok(report)
}

/// The bridge's main loop until a termination signal, its time limit or the end of the poll
/// thread: a clock ping, a line for each new kind of refused frame and the run's progress at
/// every ping period ([`Pings`]). The end reason.
fn ping_until_done(
    config: &BridgeConfig,
    sync: &sync::ClockSync,
    stats: &AllStats,
    progress: Option<&progress::Writer>,
    poller: &std::thread::JoinHandle<Result<(), String>>,
) -> String {
    let mut pings = Pings {
        role: config.role,
        sync,
        stats,
        said: [[false; wire::FRAME_REJECT_KINDS]; 3],
        progress,
        poller,
    };
    let pace = Pace {
        period: config.ping_period,
        wait: WaitMode::Sleep,
        spin: Nanos(0),
        behind: Behind::CatchUp,
    };
    let limits = Limits {
        cycles: None,
        duration: config.max_duration,
    };
    match drive(&mut pings, realtime::now(), &pace, &limits).end {
        End::Signal => "termination signal",
        End::TimeLimit => "time limit",
        End::CycleLimit => unreachable!("the bridge's loop has no cycle limit"),
        End::Stopped(reason) => reason,
    }
    .to_owned()
}

/// The bridge's main loop, as the driver runs it: at every ping period a clock ping, a line
/// for each new kind of refused frame, and the run's progress; it stops when the poll thread
/// ended.
struct Pings<'a> {
    role: Role,
    sync: &'a sync::ClockSync,
    stats: &'a AllStats,
    /// The reject kinds already said, per channel.
    said: [[bool; wire::FRAME_REJECT_KINDS]; 3],
    progress: Option<&'a progress::Writer>,
    poller: &'a std::thread::JoinHandle<Result<(), String>>,
}

impl Periodic for Pings<'_> {
    type Stop = &'static str;

    fn stop_before(&self, _cycles: u64) -> Option<&'static str> {
        self.poller.is_finished().then_some("the poll thread ended")
    }

    fn cycle(&mut self, _k: u64, _deadline: Nanos, _wake: Nanos) -> Flow<&'static str> {
        self.sync.ping();
        say_new_rejects(self.role, self.stats, &mut self.said);
        let state_stats = &self.stats[channel_index(Channel::PlantState)];
        if let (Some(w), Some(t)) = (self.progress, state_stats.newest_run_time()) {
            w.write(t);
        }
        Flow::Next
    }
}

/// Starts the thread that resets zenoh's connection when the link is back but the connection
/// waits for TCP's retransmission timer ([`relink`]). Its own thread, once per ping period:
/// the main loop's ping blocks in zenoh while the link is down. Returns the resets.
fn spawn_relink(
    config: &BridgeConfig,
    heard: Arc<sync::Heard>,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<u64>, BridgeError> {
    let (mut relink, problems) = relink::Relink::new(
        &config.endpoints.listen,
        &config.endpoints.connect,
        config.ping_period,
    );
    let role = config.role.name();
    for p in &problems {
        say_line(&format!(
            "funnelrt bridge ({role}): warning: link probe: {p} (a link outage then ends at \
             TCP's next retransmission, not at once)"
        ));
    }
    let period = config.ping_period;
    std::thread::Builder::new()
        .name("bridge-relink".into())
        .spawn(move || {
            let mut next = realtime::now();
            while relink.is_active() && !stop.load(Ordering::Acquire) {
                if let Some((silence, n)) = relink.tick(realtime::now(), heard.at()) {
                    say_line(&format!(
                        "funnelrt bridge ({role}): zenoh silent for {:.0} ms while the link \
                         probe answers: reset {n} TCP connection(s) stuck in retransmission \
                         backoff",
                        silence.0 as f64 / 1e6
                    ));
                }
                next = next + period;
                realtime::wait_until(next, WaitMode::Sleep, Nanos(0));
            }
            relink.resets
        })
        .map_err(|e| BridgeError::Other(format!("cannot start the relink thread: {e}")))
}

/// Starts the poll thread; its iceoryx2 node and ports are created on it (they are not `Send`),
/// but for the input channel shared with the state's callback (`answer`).
fn spawn_poller(
    config: &BridgeConfig,
    session: &zenoh::Session,
    stats: &AllStats,
    answer: Option<Arc<Answer>>,
    stop: Arc<AtomicBool>,
) -> Result<std::thread::JoinHandle<Result<(), String>>, BridgeError> {
    let (role, prefix, poll) = (config.role, config.prefix.clone(), config.poll);
    let priority = config
        .poll_priority
        .filter(|_| config.fifo_priority.is_some());
    let (session, stats) = (session.clone(), stats.clone());
    let (ready_tx, ready_rx) = std::sync::mpsc::channel();
    let handle = std::thread::Builder::new()
        .name("bridge-poll".into())
        .spawn(move || {
            if let Some(p) = priority {
                let param = libc::sched_param {
                    sched_priority: p.clamp(1, 99),
                };
                // SAFETY: pid 0 is the calling thread; param is valid. A refusal leaves the
                // thread at the process's priority (the process was raised already).
                unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
            }
            let opened = open_outgoing(role, &prefix, &session, &stats, answer.is_none());
            let (_node, (state, input, telemetry)) = match opened {
                Ok(ports) => {
                    let _ = ready_tx.send(Ok(()));
                    ports
                }
                Err(e) => {
                    let _ = ready_tx.send(Err(e.to_string()));
                    return Err(e.to_string());
                }
            };
            while !stop.load(Ordering::Acquire) {
                // One receive per channel per round: bounded, and latest value.
                if let Some(o) = &state {
                    o.poll();
                }
                if let Some(o) = &input {
                    o.poll();
                }
                if let Some(a) = &answer {
                    a.poll();
                }
                if let Some(o) = &telemetry {
                    o.poll();
                }
                forward::nap(poll);
            }
            Ok(())
        })
        .map_err(|e| BridgeError::Other(format!("cannot start the poll thread: {e}")))?;
    match ready_rx.recv() {
        Ok(Ok(())) => Ok(handle),
        Ok(Err(e)) => Err(BridgeError::Other(e)),
        Err(_) => Err(BridgeError::Other("the poll thread died at setup".into())),
    }
}

/// The outgoing channels of `role`, each `Some` when the role sends it.
type OutgoingPorts = (
    Option<Outgoing<StateMsg>>,
    Option<Outgoing<ControlInput>>,
    Option<Outgoing<ControllerTelemetry>>,
);

/// The ports of `role`'s outgoing channels on a new node; the input's only with `with_input`
/// (without, [`Answer`] has it).
fn open_outgoing(
    role: Role,
    prefix: &str,
    session: &zenoh::Session,
    stats: &AllStats,
    with_input: bool,
) -> Result<(services::IpcNode, OutgoingPorts), services::SetupError> {
    let node = services::create_node(&format!("funnelrt_bridge_{}_out", role.name()))?;
    let sends =
        |c: Channel| role.outgoing().contains(&c) && (with_input || c != Channel::ControlInput);
    let st = |c: Channel| stats[channel_index(c)].clone();
    let ports = (
        sends(Channel::PlantState)
            .then(|| Outgoing::open(&node, session, prefix, st(Channel::PlantState)))
            .transpose()?,
        sends(Channel::ControlInput)
            .then(|| Outgoing::open(&node, session, prefix, st(Channel::ControlInput)))
            .transpose()?,
        sends(Channel::Telemetry)
            .then(|| Outgoing::open(&node, session, prefix, st(Channel::Telemetry)))
            .transpose()?,
    );
    Ok((node, ports))
}

/// Prints one line per channel and reject reason the first time it happens (off the sample
/// path: the main thread looks at the counters once per ping).
fn say_new_rejects(role: Role, stats: &AllStats, said: &mut [[bool; wire::FRAME_REJECT_KINDS]; 3]) {
    for &c in role.incoming() {
        let i = channel_index(c);
        for (k, n) in stats[i].rejected().iter().enumerate() {
            if *n > 0 && !said[i][k] {
                said[i][k] = true;
                say_line(&format!(
                    "funnelrt bridge ({}): refused {} on {}: {}",
                    role.name(),
                    FrameReject::ALL[k].name(),
                    c.suffix(),
                    FrameReject::ALL[k].explain()
                ));
            }
        }
    }
}

fn channel_reports(role: Role, stats: &AllStats) -> Vec<ChannelReport> {
    let out = role.outgoing().iter().map(|&c| (c, "out"));
    let inc = role.incoming().iter().map(|&c| (c, "in"));
    out.chain(inc)
        .map(|(c, dir)| ChannelReport::of(c.suffix(), dir, &stats[channel_index(c)]))
        .collect()
}

/// The report's file name for `role`.
pub fn report_file(role: Role) -> String {
    format!("bridge-{}.json", role.name())
}

fn write_report(
    dir: &std::path::Path,
    role: Role,
    report: &BridgeReport,
) -> Result<(), BridgeError> {
    let path = dir.join(report_file(role));
    let io = |e: std::io::Error| BridgeError::Other(format!("{}: {e}", path.display()));
    std::fs::create_dir_all(dir).map_err(io)?;
    let mut text = serde_json::to_string_pretty(report)
        .map_err(|e| BridgeError::Other(format!("{}: {e}", path.display())))?;
    text.push('\n');
    std::fs::write(&path, text).map_err(io)
}
