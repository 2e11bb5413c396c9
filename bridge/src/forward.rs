//! The two directions of a channel across the link.
//!
//! Out: [`Outgoing::poll`] takes the newest local sample (iceoryx2, latest value) and puts its
//! frame on zenoh; the bridge's poll thread calls it for each outgoing channel every poll
//! interval (bounded: one receive per channel per round), and on the controller's host the zenoh
//! callback of a state may call it too ([`crate::answer`]). In: [`subscribe`] declares a zenoh
//! callback subscriber that checks each frame ([`crate::wire::decode`], then the sequence per
//! session), translates its times into the local clock ([`crate::clock`]) and publishes it into
//! the local iceoryx2 service at once, on zenoh's receiving thread. The local service keeps the
//! latest-value semantics (history 1, buffer 1, safe overflow): a reader finds the newest
//! sample, whichever side of the link wrote it. The payload checks (schema, dimensions, finite
//! values, bounds) stay with the reader that knows its model (`shared/wire/src/inbox.rs`), as on
//! one host.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, AtomicI64, AtomicU64, Ordering};

use funnelrt_shared::process::Sequenced;
use funnelrt_shared::services::{Ipc, IpcThreadsafe, Latest, Sender, SetupError};
use funnelrt_shared::time::Nanos;
use iceoryx2::node::Node;
use iceoryx2::service::Service;
use zenoh::Wait as _;

use crate::clock::{ClockEstimate, Clocked};
use crate::wire::{self, FRAME_REJECT_KINDS, FrameReject, MAX_FRAME, Plain};

/// Counts of one channel through one bridge (atomics: written on zenoh's and the poll thread,
/// read by the main thread).
#[derive(Debug)]
pub struct ChannelStats {
    /// Local samples put on zenoh.
    pub sent: AtomicU64,
    /// Of `sent`, those put by the zenoh callback of a received state ([`crate::answer`]).
    pub answered: AtomicU64,
    /// Frames received from the peer.
    pub received: AtomicU64,
    /// Received frames published into the local service.
    pub forwarded: AtomicU64,
    /// Received frames with times dropped because the clock estimate had not settled yet.
    pub before_sync: AtomicU64,
    /// Received frames dropped, per [`FrameReject`].
    pub rejected: [AtomicU64; FRAME_REJECT_KINDS],
    /// Failed iceoryx2 receives or publishes, or zenoh puts.
    pub io_faults: AtomicU64,
    /// The run time ([`Clocked::run_time`], ns) of the newest sample carried either way,
    /// [`NO_RUN_TIME`] before the first: the run's progress as this bridge sees it.
    pub newest_run_time: AtomicI64,
}

/// [`ChannelStats::newest_run_time`] before any sample.
pub const NO_RUN_TIME: i64 = i64::MIN;

impl Default for ChannelStats {
    fn default() -> Self {
        Self {
            sent: AtomicU64::default(),
            answered: AtomicU64::default(),
            received: AtomicU64::default(),
            forwarded: AtomicU64::default(),
            before_sync: AtomicU64::default(),
            rejected: Default::default(),
            io_faults: AtomicU64::default(),
            newest_run_time: AtomicI64::new(NO_RUN_TIME),
        }
    }
}

impl ChannelStats {
    pub(crate) fn bump(counter: &AtomicU64) {
        counter.fetch_add(1, Ordering::Relaxed);
    }

    /// Rejected frames per reason.
    pub fn rejected(&self) -> [u64; FRAME_REJECT_KINDS] {
        core::array::from_fn(|i| self.rejected[i].load(Ordering::Relaxed))
    }

    /// Notes the run time of a sample carried (the newest stays: a late one does not move it
    /// back).
    fn carried(&self, run_time: Nanos) {
        self.newest_run_time
            .fetch_max(run_time.0, Ordering::Relaxed);
    }

    /// The run time of the newest sample carried, None before the first.
    pub fn newest_run_time(&self) -> Option<Nanos> {
        let t = self.newest_run_time.load(Ordering::Relaxed);
        (t != NO_RUN_TIME).then_some(Nanos(t))
    }
}

/// A payload the bridge carries: raw bytes, ordered by session and sequence, with times to
/// translate.
pub trait Bridged: Plain + Sequenced + Clocked + Send + Sync {}
impl<T: Plain + Sequenced + Clocked + Send + Sync> Bridged for T {}

/// The zenoh key of a channel under the run's service prefix (the iceoryx2 service name).
pub fn key<T: Bridged>(prefix: &str) -> String {
    T::CHANNEL.service_name(prefix)
}

/// What one [`Outgoing::poll`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Polled {
    /// A new local sample was taken and put on zenoh (or the put failed: `io_faults`).
    Sent,
    /// No new local sample.
    Nothing,
    /// The other thread that polls this channel is in the middle of a poll (nothing done).
    Busy,
}

/// The local reader and the zenoh writer of one outgoing channel (service type `S`: [`Ipc`]
/// for the poll thread alone, [`IpcThreadsafe`] when the zenoh callback polls it too).
pub struct Outgoing<T: Bridged, S: Service = Ipc> {
    rx: Latest<T, S>,
    publisher: zenoh::pubsub::Publisher<'static>,
    hash: u64,
    /// Held from the receive to the end of the put: with two polling threads each sample is
    /// taken once and put in order. A try-flag, never waited on.
    busy: AtomicBool,
    stats: Arc<ChannelStats>,
}

impl<T: Bridged, S: Service> Outgoing<T, S> {
    /// Subscribes to the local channel of `T` on `node` and declares its zenoh publisher.
    pub fn open(
        node: &Node<S>,
        session: &zenoh::Session,
        prefix: &str,
        stats: Arc<ChannelStats>,
    ) -> Result<Self, SetupError> {
        let rx = Latest::<T, S>::open(node, prefix)?;
        let publisher = session
            .declare_publisher(key::<T>(prefix))
            .wait()
            .map_err(|e| SetupError {
                what: "zenoh publisher",
                name: key::<T>(prefix),
                detail: e.to_string(),
            })?;
        Ok(Self {
            rx,
            publisher,
            hash: wire::type_hash::<T>(),
            busy: AtomicBool::new(false),
            stats,
        })
    }

    /// The channel's counters.
    pub fn stats(&self) -> &ChannelStats {
        &self.stats
    }

    /// Forwards the newest local sample if there is a new one and no other thread is polling
    /// this channel right now.
    ///
    /// # Allocation
    /// None in the bridge's code (a fixed frame buffer on the stack); zenoh copies the frame
    /// into a buffer of its own per put (counted in `bridge/tests/allocations.rs`).
    pub fn poll(&self) -> Polled {
        if self.busy.swap(true, Ordering::Acquire) {
            return Polled::Busy;
        }
        let polled = match self.rx.newest() {
            Ok(Some(value)) => {
                let mut buf = [0u8; MAX_FRAME];
                let n = wire::encode(&value, self.hash, &mut buf);
                self.stats.carried(value.run_time());
                match self.publisher.put(&buf[..n]).wait() {
                    Ok(()) => ChannelStats::bump(&self.stats.sent),
                    Err(_) => ChannelStats::bump(&self.stats.io_faults),
                }
                Polled::Sent
            }
            Ok(None) => Polled::Nothing,
            Err(_) => {
                ChannelStats::bump(&self.stats.io_faults);
                Polled::Nothing
            }
        };
        self.busy.store(false, Ordering::Release);
        polled
    }
}

/// The newest (session, seq) forwarded, lock-free: zenoh delivers one channel's frames on one
/// receiving task, so the check and the store do not race in practice, and a race could only
/// let one frame of equal order through to the reader's own sequence guard.
#[derive(Default)]
struct AtomicSeqGuard {
    session: AtomicU64,
    seq: AtomicU64,
}

impl AtomicSeqGuard {
    fn accept(&self, session: u64, seq: u64) -> bool {
        let last_session = self.session.load(Ordering::Acquire);
        if last_session == session && seq <= self.seq.load(Ordering::Acquire) {
            return false;
        }
        self.seq.store(seq, Ordering::Release);
        self.session.store(session, Ordering::Release);
        true
    }
}

/// Checks one received frame and publishes it locally (the body of the zenoh callback); true
/// when it was published.
///
/// # Allocation
/// None in the bridge's code (the frame is read into a stack value; iceoryx2 0.9.3's
/// `send_copy` does not allocate).
fn deliver<T: Bridged>(
    frame: &[u8],
    hash: u64,
    guard: &AtomicSeqGuard,
    clock: &ClockEstimate,
    tx: &Sender<T, IpcThreadsafe>,
    stats: &ChannelStats,
) -> bool {
    ChannelStats::bump(&stats.received);
    let mut msg = match wire::decode::<T>(frame, hash) {
        Ok(msg) => msg,
        Err(reject) => {
            ChannelStats::bump(&stats.rejected[reject as usize]);
            return false;
        }
    };
    if T::HAS_TIMES {
        match clock.offset() {
            Some(peer_minus_local) => msg.to_local(peer_minus_local),
            None => {
                ChannelStats::bump(&stats.before_sync);
                return false;
            }
        }
    }
    if !guard.accept(msg.session(), msg.seq()) {
        ChannelStats::bump(&stats.rejected[FrameReject::SeqBackwards as usize]);
        return false;
    }
    stats.carried(msg.run_time());
    match tx.send(&msg) {
        Ok(()) => {
            ChannelStats::bump(&stats.forwarded);
            true
        }
        Err(_) => {
            ChannelStats::bump(&stats.io_faults);
            false
        }
    }
}

/// Opens the local publisher of `T` on `node` and declares the zenoh callback subscriber that
/// feeds it from the peer; `then` runs on the callback after each frame it published.
pub fn subscribe<T: Bridged + 'static>(
    node: &Node<IpcThreadsafe>,
    session: &zenoh::Session,
    prefix: &str,
    clock: Arc<ClockEstimate>,
    stats: Arc<ChannelStats>,
    then: impl Fn() + Send + Sync + 'static,
) -> Result<zenoh::pubsub::Subscriber<()>, SetupError> {
    let tx = Sender::<T, IpcThreadsafe>::open(node, prefix)?;
    let hash = wire::type_hash::<T>();
    let guard = AtomicSeqGuard::default();
    session
        .declare_subscriber(key::<T>(prefix))
        .callback(move |sample| {
            let payload = sample.payload().to_bytes();
            if deliver(&payload, hash, &guard, &clock, &tx, &stats) {
                then();
            }
        })
        .wait()
        .map_err(|e| SetupError {
            what: "zenoh subscriber",
            name: key::<T>(prefix),
            detail: e.to_string(),
        })
}

/// Sleeps `d` (relative), for the poll thread's interval.
pub fn nap(d: Nanos) {
    let ts = libc::timespec {
        tv_sec: d.0 / 1_000_000_000,
        tv_nsec: d.0 % 1_000_000_000,
    };
    // SAFETY: a valid timespec on the stack; an interrupted sleep just ends early.
    unsafe { libc::clock_nanosleep(libc::CLOCK_MONOTONIC, 0, &ts, std::ptr::null_mut()) };
}
