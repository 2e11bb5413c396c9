//! The ping-pong between the two bridges that feeds [`crate::clock::ClockEstimate`]: each bridge
//! pings (`P/bridge/ping/<role>`) and answers the peer's pings at once from the zenoh callback
//! (`P/bridge/pong/<peer role>`); the answers to its own pings come back on its pong key.

use std::sync::Arc;
use std::sync::atomic::{AtomicI64, Ordering};

use funnelrt_shared::realtime;
use funnelrt_shared::services::SetupError;
use funnelrt_shared::time::Nanos;
use zenoh::Wait as _;

use crate::Role;
use crate::clock::{ClockEstimate, Exchange};

/// `FRTS`: the first word of a ping or pong.
const MAGIC: u32 = u32::from_le_bytes(*b"FRTS");
/// Bytes of a ping or pong: magic, then t1, t2, t3 as i64.
const LEN: usize = 32;

fn encode(t: [i64; 3]) -> [u8; LEN] {
    let mut b = [0; LEN];
    b[0..4].copy_from_slice(&MAGIC.to_le_bytes());
    for (i, v) in t.iter().enumerate() {
        b[8 + 8 * i..16 + 8 * i].copy_from_slice(&v.to_le_bytes());
    }
    b
}

fn decode(b: &[u8]) -> Option<[i64; 3]> {
    if b.len() != LEN || b[0..4] != MAGIC.to_le_bytes() {
        return None;
    }
    let word = |i: usize| i64::from_le_bytes(b[8 + 8 * i..16 + 8 * i].try_into().unwrap_or([0; 8]));
    Some([word(0), word(1), word(2)])
}

fn key(prefix: &str, kind: &str, role: Role) -> String {
    format!("{prefix}/bridge/{kind}/{}", role.name())
}

fn zenoh_error(what: &'static str, name: String, e: impl std::fmt::Display) -> SetupError {
    SetupError {
        what,
        name,
        detail: e.to_string(),
    }
}

/// The declared ping side of one bridge: [`Self::ping`] sends one; the subscribers answer the
/// peer's pings and collect the answers to ours.
pub struct ClockSync {
    ping: zenoh::pubsub::Publisher<'static>,
    _answer: zenoh::pubsub::Subscriber<()>,
    _collect: zenoh::pubsub::Subscriber<()>,
    heard: Arc<Heard>,
}

/// When zenoh last carried a ping or a pong from the peer (local clock): the link's silence is
/// measured from it. Shared with the thread that watches for a stuck link (`crate::relink`),
/// which must not wait on zenoh (a put blocks while the link is down).
#[derive(Debug)]
pub struct Heard(AtomicI64);

/// [`Heard`] before the peer's first message.
const NEVER: i64 = i64::MIN;

impl Heard {
    fn new() -> Self {
        Self(AtomicI64::new(NEVER))
    }

    fn mark(&self, t: i64) {
        self.0.store(t, Ordering::Relaxed);
    }

    /// The time of the peer's last ping or pong, None before the first.
    pub fn at(&self) -> Option<Nanos> {
        let t = self.0.load(Ordering::Relaxed);
        (t != NEVER).then_some(Nanos(t))
    }
}

impl ClockSync {
    /// Declares the publishers and subscribers of `role`'s bridge.
    pub fn declare(
        session: &zenoh::Session,
        prefix: &str,
        role: Role,
        clock: Arc<ClockEstimate>,
    ) -> Result<Self, SetupError> {
        let heard = Arc::new(Heard::new());
        let ping_key = key(prefix, "ping", role);
        let ping = session
            .declare_publisher(ping_key.clone())
            .wait()
            .map_err(|e| zenoh_error("zenoh publisher", ping_key, e))?;
        let pong_key = key(prefix, "pong", role.peer());
        let pong = session
            .declare_publisher(pong_key.clone())
            .wait()
            .map_err(|e| zenoh_error("zenoh publisher", pong_key, e))?;
        let peer_ping = key(prefix, "ping", role.peer());
        let heard_ping = heard.clone();
        let answer = session
            .declare_subscriber(peer_ping.clone())
            .callback(move |sample| {
                let t2 = realtime::now().0;
                heard_ping.mark(t2);
                if let Some([t1, _, _]) = decode(&sample.payload().to_bytes()) {
                    let frame = encode([t1, t2, realtime::now().0]);
                    let _ = pong.put(&frame[..]).wait();
                }
            })
            .wait()
            .map_err(|e| zenoh_error("zenoh subscriber", peer_ping, e))?;
        let my_pong = key(prefix, "pong", role);
        let heard_pong = heard.clone();
        let collect = session
            .declare_subscriber(my_pong.clone())
            .callback(move |sample| {
                let t4 = realtime::now().0;
                heard_pong.mark(t4);
                if let Some([t1, t2, t3]) = decode(&sample.payload().to_bytes()) {
                    clock.add(Exchange { t1, t2, t3, t4 });
                }
            })
            .wait()
            .map_err(|e| zenoh_error("zenoh subscriber", my_pong, e))?;
        Ok(Self {
            ping,
            _answer: answer,
            _collect: collect,
            heard,
        })
    }

    /// When zenoh last carried a ping or a pong from the peer ([`Heard`]).
    pub fn heard(&self) -> Arc<Heard> {
        self.heard.clone()
    }

    /// Sends one ping stamped now.
    pub fn ping(&self) {
        let frame = encode([realtime::now().0, 0, 0]);
        let _ = self.ping.put(&frame[..]).wait();
    }
}
