//! The iceoryx2 services between the processes, declared once: name, payload type, history and
//! buffer sizes. Both sides (and peers in other languages, `docs/protocol.md`) open them with the
//! same settings through [`open_channel`], so they cannot disagree.
//!
//! Semantics are latest value: history 1, subscriber buffer 1 and safe overflow, so a slow reader
//! finds the newest sample and never a queue of old ones ([`Latest::newest`]).
//!
//! The ports are thin wrappers whose per-cycle calls ([`Latest::newest`], [`Sender::send`],
//! [`Wakeup::notify`], [`WakeupListener::wait`]) allocate nothing on iceoryx2 0.9.3 (proved by
//! the counting-allocator tests in `tests/hil_allocations.rs`). The bounded wait uses poll(2) on
//! the listener's file descriptor, because 0.9.3's `timed_wait_*` and `WaitSet` allocate on every
//! call.

use core::fmt::Debug;

use iceoryx2::node::NodeView as _;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;
use iceoryx2::service::Service;
use iceoryx2::service::port_factory::{event, publish_subscribe};

use crate::msg::{ControlInput, ControllerTelemetry, StateMsg};
use funnelrt_model::time::Nanos;

/// The iceoryx2 service type of every channel: inter-process, shared memory.
pub type Ipc = ipc::Service;

/// A node of [`Ipc`], for users of this module that do not depend on iceoryx2 themselves.
pub type IpcNode = Node<Ipc>;

/// The same inter-process service with thread-safe ports (the shared memory and names are
/// those of [`Ipc`], so both kinds of port meet on one service): for the bridge, whose zenoh
/// callback publishes from zenoh's own threads.
pub type IpcThreadsafe = ipc_threadsafe::Service;

/// The default service prefix; tests and parallel runs pass their own (`--services`).
pub const DEFAULT_PREFIX: &str = "funnelrt";

/// The three publish-subscribe channels of a run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Channel {
    /// Plant → controller: [`StateMsg`], every plant step.
    PlantState,
    /// Controller → plant: [`ControlInput`], every controller cycle.
    ControlInput,
    /// Controller → anyone: [`ControllerTelemetry`], every controller cycle.
    Telemetry,
}

impl Channel {
    /// The last part of the service name.
    pub fn suffix(self) -> &'static str {
        match self {
            Channel::PlantState => "plant_state",
            Channel::ControlInput => "control_input",
            Channel::Telemetry => "telemetry",
        }
    }

    /// The full service name under `prefix`, e.g. `funnelrt/plant_state`.
    pub fn service_name(self, prefix: &str) -> String {
        format!("{prefix}/{}", self.suffix())
    }

    /// The largest subscriber buffer of the channel: 1 (latest value) for the loop's two
    /// channels; [`settings::TELEMETRY_BUFFER_SIZE`] for the telemetry, whose readers (a
    /// monitor, a recorder) want every sample and may be descheduled for a while. The
    /// publisher's cost per send does not depend on it (safe overflow drops the oldest).
    pub fn subscriber_max_buffer_size(self) -> usize {
        match self {
            Channel::PlantState | Channel::ControlInput => settings::SUBSCRIBER_MAX_BUFFER_SIZE,
            Channel::Telemetry => settings::TELEMETRY_BUFFER_SIZE,
        }
    }

    /// The name of the event service that announces a new sample on this channel.
    pub fn event_name(self, prefix: &str) -> String {
        format!("{prefix}/{}/ready", self.suffix())
    }
}

/// A payload type bound to its channel, so that a channel cannot be opened with the wrong type.
pub trait ChannelPayload: Debug + Copy + ZeroCopySend + 'static {
    /// The channel this payload travels on.
    const CHANNEL: Channel;
}

impl ChannelPayload for StateMsg {
    const CHANNEL: Channel = Channel::PlantState;
}
impl ChannelPayload for ControlInput {
    const CHANNEL: Channel = Channel::ControlInput;
}
impl ChannelPayload for ControllerTelemetry {
    const CHANNEL: Channel = Channel::Telemetry;
}

/// Service settings shared by every channel (also written in `docs/protocol.md`).
pub mod settings {
    /// Samples a late subscriber receives on connecting.
    pub const HISTORY_SIZE: usize = 1;
    /// Samples a subscriber buffers; with safe overflow the oldest is replaced.
    pub const SUBSCRIBER_MAX_BUFFER_SIZE: usize = 1;
    /// Samples a telemetry subscriber may buffer: 256 ms at 1 kHz, 25.6 ms at 10 kHz, so a
    /// reader polling every millisecond sees every sample unless it is held off that long.
    pub const TELEMETRY_BUFFER_SIZE: usize = 256;
    /// Publishers per channel: the live one plus a restarted one whose dead predecessor has not
    /// been cleaned up yet.
    pub const MAX_PUBLISHERS: usize = 2;
    /// Subscribers per channel: the peer, a monitor, a benchmark, and a spare.
    pub const MAX_SUBSCRIBERS: usize = 4;
    /// Nodes per service.
    pub const MAX_NODES: usize = 8;
}

/// Why a port could not be set up (setup only; the loop uses [`IoFault`]).
#[derive(Debug, thiserror::Error)]
#[error("iceoryx2: {what} `{name}`: {detail}")]
pub struct SetupError {
    /// What was being created.
    pub what: &'static str,
    /// The node or service name.
    pub name: String,
    /// The iceoryx2 error, formatted.
    pub detail: String,
}

impl SetupError {
    fn new(what: &'static str, name: &str, err: impl Debug) -> Self {
        Self {
            what,
            name: name.to_owned(),
            detail: format!("{err:?}"),
        }
    }
}

/// A failed send or receive inside the loop: counted, never formatted there.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct IoFault;

/// Sets iceoryx2's log level to Error before its first use: its "no config file was loaded,
/// defaults are used" warning is expected for us (we rely on the defaults).
fn quiet() {
    set_log_level(LogLevel::Error);
}

/// Creates a node named `name` with iceoryx2's log level at Error (its "no config file" warning
/// is noise for us) and its signal handling off: the processes handle SIGINT/SIGTERM themselves
/// ([`crate::realtime::termination`]).
pub fn create_node(name: &str) -> Result<Node<Ipc>, SetupError> {
    create_node_of::<Ipc>(name)
}

/// As [`create_node`], for a node of service type `S` (the bridge's [`IpcThreadsafe`]).
pub fn create_node_of<S: Service>(name: &str) -> Result<Node<S>, SetupError> {
    quiet();
    let node_name = NodeName::new(name).map_err(|e| SetupError::new("node name", name, e))?;
    NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .map_err(|e| {
            let mut err = SetupError::new("node", name, e);
            if let Some(hint) = foreign_root_hint() {
                err.detail.push_str(&hint);
            }
            err
        })
}

/// Why node creation fails for a user who cannot write iceoryx2's root directory (another user,
/// typically root, ran funnelrt first and created it with mode 0750), and the fix; `None`
/// when the directory is missing or writable.
fn foreign_root_hint() -> Option<String> {
    use std::os::unix::ffi::OsStrExt as _;
    use std::os::unix::fs::MetadataExt as _;
    let root = Config::global_config().global.root_path().to_string();
    let meta = std::fs::metadata(&root).ok()?;
    let c_root = std::ffi::CString::new(std::path::Path::new(&root).as_os_str().as_bytes()).ok()?;
    // SAFETY: a valid NUL-terminated path; access(2) only reads it.
    if unsafe { libc::access(c_root.as_ptr(), libc::W_OK | libc::X_OK) } == 0 {
        return None;
    }
    // SAFETY: plain syscall.
    let me = unsafe { libc::geteuid() };
    Some(format!(
        " (iceoryx2's directory {root} belongs to uid {} with mode {:o}, and this user (uid \
         {me}) cannot write it: another user ran funnelrt first. Run funnelrt as that user, \
         or, while no run is active, remove {root} as that user (e.g. `sudo rm -rf {root}`))",
        meta.uid(),
        meta.mode() & 0o7777
    ))
}

/// iceoryx2's root directory (its default configuration: `/tmp/iceoryx2/`), which a test
/// host of `funnelrt run --two-hosts` mounts a private tmpfs on, beside `/dev/shm`.
pub fn root_dir() -> String {
    quiet();
    Config::global_config().global.root_path().to_string()
}

/// Removes the shared-memory resources of nodes whose process died (SIGKILL, crash), so that a
/// restarted process can take their place without anyone cleaning `/dev/shm` by hand. Returns
/// the number of dead nodes found. Call at startup, before opening services.
pub fn cleanup_dead_nodes() -> usize {
    quiet();
    let mut dead = 0;
    let _ = Node::<Ipc>::list(Config::global_config(), |state| {
        if let NodeState::Dead(view) = state {
            dead += 1;
            let _ = view.try_remove_stale_resources();
        }
        CallbackProgression::Continue
    });
    dead
}

/// Opens (or creates) the publish-subscribe service of payload `T` under `prefix`, with the
/// settings of [`settings`].
pub fn open_channel<T: ChannelPayload, S: Service>(
    node: &Node<S>,
    prefix: &str,
) -> Result<publish_subscribe::PortFactory<S, T, ()>, SetupError> {
    channel_builder::<T, S>(node, prefix, true)
}

/// The service of `T` under `prefix` with the settings of [`settings`]: opened or created
/// (`create`), or only opened.
fn channel_builder<T: ChannelPayload, S: Service>(
    node: &Node<S>,
    prefix: &str,
    create: bool,
) -> Result<publish_subscribe::PortFactory<S, T, ()>, SetupError> {
    let name = T::CHANNEL.service_name(prefix);
    let service_name =
        ServiceName::new(&name).map_err(|e| SetupError::new("service name", &name, e))?;
    let builder = node
        .service_builder(&service_name)
        .publish_subscribe::<T>()
        .history_size(settings::HISTORY_SIZE)
        .subscriber_max_buffer_size(T::CHANNEL.subscriber_max_buffer_size())
        .enable_safe_overflow(true)
        .max_publishers(settings::MAX_PUBLISHERS)
        .max_subscribers(settings::MAX_SUBSCRIBERS)
        .max_nodes(settings::MAX_NODES);
    let what = "publish-subscribe service";
    if create {
        builder
            .open_or_create()
            .map_err(|e| SetupError::new(what, &name, e))
    } else {
        builder.open().map_err(|e| SetupError::new(what, &name, e))
    }
}

/// The prefixes of the runs whose telemetry service exists and has a live node (iceoryx2
/// service discovery, `Service::list`), sorted. Services of dead runs are left out.
pub fn running_prefixes() -> Result<Vec<String>, SetupError> {
    let mut prefixes: Vec<String> = running_runs()?.into_iter().map(|r| r.prefix).collect();
    prefixes.dedup();
    Ok(prefixes)
}

/// A run found by service discovery: its prefix and the processes with a live node on its
/// telemetry service (the controller, and readers such as the launcher or a monitor).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunningRun {
    /// The run's service prefix.
    pub prefix: String,
    /// Process ids of the live nodes on `<prefix>/telemetry`, sorted.
    pub pids: Vec<i32>,
}

/// The runs whose telemetry service has a live node, sorted by prefix (see
/// [`running_prefixes`]); the process ids let a reader tell a new run on the same prefix from
/// the one it saw end.
pub fn running_runs() -> Result<Vec<RunningRun>, SetupError> {
    quiet();
    let suffix = format!("/{}", Channel::Telemetry.suffix());
    let mut runs = Vec::new();
    Ipc::list(Config::global_config(), |service| {
        let name = service.static_details.name().to_string();
        let mut pids: Vec<i32> = service
            .dynamic_details
            .as_ref()
            .map(|d| {
                d.nodes
                    .iter()
                    .filter_map(|n| match n {
                        NodeState::Alive(view) => Some(view.id().pid().value()),
                        _ => None,
                    })
                    .collect()
            })
            .unwrap_or_default();
        pids.sort_unstable();
        pids.dedup();
        if let Some(prefix) = name.strip_suffix(&suffix)
            && !pids.is_empty()
        {
            runs.push(RunningRun {
                prefix: prefix.to_owned(),
                pids,
            });
        }
        CallbackProgression::Continue
    })
    .map_err(|e| SetupError::new("service list", "", e))?;
    runs.sort_by(|a, b| a.prefix.cmp(&b.prefix));
    Ok(runs)
}

/// Opens (or creates) the event service announcing new samples of `channel`.
pub fn open_event(
    node: &Node<Ipc>,
    prefix: &str,
    channel: Channel,
) -> Result<event::PortFactory<Ipc>, SetupError> {
    let name = channel.event_name(prefix);
    let service_name =
        ServiceName::new(&name).map_err(|e| SetupError::new("service name", &name, e))?;
    node.service_builder(&service_name)
        .event()
        .open_or_create()
        .map_err(|e| SetupError::new("event service", &name, e))
}

/// The sending end of a channel (service type `S`: [`Ipc`], or [`IpcThreadsafe`] for a port
/// shared between threads).
pub struct Sender<T: ChannelPayload, S: Service = Ipc> {
    publisher: Publisher<S, T, ()>,
}

impl<T: ChannelPayload, S: Service> Sender<T, S> {
    /// Creates the publisher on `node` for the channel of `T` under `prefix`.
    pub fn open(node: &Node<S>, prefix: &str) -> Result<Self, SetupError> {
        let service = open_channel::<T, S>(node, prefix)?;
        let publisher = service
            .publisher_builder()
            .max_loaned_samples(2)
            .create()
            .map_err(|e| SetupError::new("publisher", &T::CHANNEL.service_name(prefix), e))?;
        Ok(Self { publisher })
    }

    /// Publishes one sample by copy into shared memory.
    ///
    /// # Allocation
    /// None (iceoryx2 0.9.3 `send_copy`).
    pub fn send(&self, value: &T) -> Result<(), IoFault> {
        self.publisher
            .send_copy(*value)
            .map(|_| ())
            .map_err(|_| IoFault)
    }
}

/// A subscriber on the channel of `T` under `prefix` with a buffer of `buffer` samples; the
/// service is opened or created (`create`), or only opened.
fn subscribe<T: ChannelPayload, S: Service>(
    node: &Node<S>,
    prefix: &str,
    create: bool,
    buffer: usize,
) -> Result<Subscriber<S, T, ()>, SetupError> {
    channel_builder::<T, S>(node, prefix, create)?
        .subscriber_builder()
        .buffer_size(buffer)
        .create()
        .map_err(|e| SetupError::new("subscriber", &T::CHANNEL.service_name(prefix), e))
}

/// The receiving end of a channel, latest-value semantics (service type `S` as for [`Sender`]).
pub struct Latest<T: ChannelPayload, S: Service = Ipc> {
    subscriber: Subscriber<S, T, ()>,
}

impl<T: ChannelPayload, S: Service> Latest<T, S> {
    /// Creates the subscriber on `node` for the channel of `T` under `prefix`.
    pub fn open(node: &Node<S>, prefix: &str) -> Result<Self, SetupError> {
        let subscriber =
            subscribe::<T, S>(node, prefix, true, settings::SUBSCRIBER_MAX_BUFFER_SIZE)?;
        Ok(Self { subscriber })
    }

    /// As [`Self::open`], on an existing channel only: for readers
    /// outside the loop, which must not create the services of a run that is not there.
    pub fn open_existing(node: &Node<S>, prefix: &str) -> Result<Self, SetupError> {
        let subscriber =
            subscribe::<T, S>(node, prefix, false, settings::SUBSCRIBER_MAX_BUFFER_SIZE)?;
        Ok(Self { subscriber })
    }

    /// The newest sample that arrived since the last call, `None` when nothing new arrived.
    ///
    /// One receive: the buffer holds at most one sample per publisher, the newest of that
    /// publisher, and a receive returns the first publisher's that has one. With two
    /// publishers the other one's sample comes at the next call: a reader that must see the
    /// peer's sample whatever another publisher sends drains with repeated calls
    /// (the checked inbox, [`crate::inbox`]).
    ///
    /// # Allocation
    /// None (iceoryx2 0.9.3 `receive`).
    pub fn newest(&self) -> Result<Option<T>, IoFault> {
        match self.subscriber.receive() {
            Ok(sample) => Ok(sample.map(|s| *s.payload())),
            Err(_) => Err(IoFault),
        }
    }
}

/// A reader of every sample of a channel in order, up to the channel's buffer
/// ([`Channel::subscriber_max_buffer_size`]), on an existing channel only (it fails when the
/// channel does not exist): for readers outside the loop, such as `funnelrt monitor`.
pub struct Backlog<T: ChannelPayload> {
    subscriber: Subscriber<Ipc, T, ()>,
}

impl<T: ChannelPayload> Backlog<T> {
    /// Creates the subscriber with the channel's largest buffer; fails when the channel does
    /// not exist (no run on `prefix`).
    pub fn attach(node: &Node<Ipc>, prefix: &str) -> Result<Self, SetupError> {
        let buffer = T::CHANNEL.subscriber_max_buffer_size();
        let subscriber = subscribe::<T, Ipc>(node, prefix, false, buffer)?;
        Ok(Self { subscriber })
    }

    /// The oldest sample not yet read, `None` when there is none.
    pub fn next(&self) -> Result<Option<T>, IoFault> {
        match self.subscriber.receive() {
            Ok(sample) => Ok(sample.map(|s| *s.payload())),
            Err(_) => Err(IoFault),
        }
    }
}

/// Announces new samples of a channel (optional: for peers that block instead of polling).
pub struct Wakeup {
    notifier: Notifier<Ipc>,
}

impl Wakeup {
    /// Creates the notifier for `channel` under `prefix`.
    pub fn open(node: &Node<Ipc>, prefix: &str, channel: Channel) -> Result<Self, SetupError> {
        let notifier = open_event(node, prefix, channel)?
            .notifier_builder()
            .create()
            .map_err(|e| SetupError::new("notifier", &channel.event_name(prefix), e))?;
        Ok(Self { notifier })
    }

    /// Wakes every listener.
    ///
    /// # Allocation
    /// None.
    pub fn notify(&self) -> Result<(), IoFault> {
        self.notifier.notify().map(|_| ()).map_err(|_| IoFault)
    }
}

/// Waits for [`Wakeup::notify`] with a bound on the waiting time.
pub struct WakeupListener {
    listener: Listener<Ipc>,
    fd: i32,
}

impl WakeupListener {
    /// Creates the listener for `channel` under `prefix`.
    pub fn open(node: &Node<Ipc>, prefix: &str, channel: Channel) -> Result<Self, SetupError> {
        let listener = open_event(node, prefix, channel)?
            .listener_builder()
            .create()
            .map_err(|e| SetupError::new("listener", &channel.event_name(prefix), e))?;
        // SAFETY: the descriptor stays owned by `listener`, which lives as long as `self`.
        let fd = unsafe { listener.file_descriptor().native_handle() };
        Ok(Self { listener, fd })
    }

    /// Blocks until a notification arrives or `timeout` passes (poll(2) on the listener's
    /// descriptor), then consumes every pending notification. Returns true when woken.
    ///
    /// # Allocation
    /// None (unlike 0.9.3's `timed_wait_one`, which formats an error text on every call).
    pub fn wait(&self, timeout: Nanos) -> Result<bool, IoFault> {
        let mut pfd = libc::pollfd {
            fd: self.fd,
            events: libc::POLLIN,
            revents: 0,
        };
        let ms = ((timeout.0.clamp(0, i32::MAX as i64 * 1_000_000) + 999_999) / 1_000_000) as i32;
        // SAFETY: one valid pollfd on the stack.
        let ready = unsafe { libc::poll(&mut pfd, 1, ms) };
        if ready < 0 {
            let interrupted = std::io::Error::last_os_error().raw_os_error() == Some(libc::EINTR);
            return if interrupted { Ok(false) } else { Err(IoFault) };
        }
        let mut woken = false;
        // Bounded: notifications pending at most one per notifier and event id; 64 is ample.
        for _ in 0..64 {
            match self.listener.try_wait_one() {
                Ok(Some(_)) => woken = true,
                Ok(None) => break,
                Err(_) => return Err(IoFault),
            }
        }
        Ok(woken)
    }
}
