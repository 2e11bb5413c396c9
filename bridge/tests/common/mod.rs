//! Shared by the bridge's tests: a session of the bridge under test and, connected to it over
//! loopback, a peer that counts every sample arriving on one key (so that each put is routed
//! and written to the link, as between two hosts).

use std::sync::Arc;
use std::sync::atomic::{AtomicU64, Ordering};
use std::time::Duration;

use funnelrt_bridge::session::{self, Endpoints};
use zenoh::Wait as _;

/// The bridge's session and its counting peer; dropping it closes both.
pub struct CountingPeer {
    /// The session the code under test puts on.
    pub bridge: zenoh::Session,
    /// Samples the peer has received on the key.
    pub received: Arc<AtomicU64>,
    // Declared before the peer's session, so dropped before it.
    _subscriber: zenoh::pubsub::Subscriber<()>,
    _peer: zenoh::Session,
}

/// Opens the pair on a loopback port derived from `port_base` and the process id (tests of
/// different binaries run in parallel) and waits until the peer's subscription has reached the
/// bridge's session.
pub fn counting_peer(port_base: u32, key: String) -> CountingPeer {
    let endpoint = format!("tcp/127.0.0.1:{}", port_base + std::process::id() % 20_000);
    let bridge = session::open(&Endpoints {
        listen: vec![endpoint.clone()],
        connect: vec![],
    })
    .unwrap();
    let peer = session::open(&Endpoints {
        listen: vec![],
        connect: vec![endpoint],
    })
    .unwrap();
    let received = Arc::new(AtomicU64::new(0));
    let counter = received.clone();
    let subscriber = peer
        .declare_subscriber(key)
        .callback(move |_| {
            counter.fetch_add(1, Ordering::Relaxed);
        })
        .wait()
        .unwrap();
    std::thread::sleep(Duration::from_millis(1500));
    CountingPeer {
        bridge,
        received,
        _subscriber: subscriber,
        _peer: peer,
    }
}
