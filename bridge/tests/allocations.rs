//! The bridge's per-sample work allocates nothing after setup (counting allocator, per
//! thread): on the sending side the local receive and the frame encoding, on the receiving side
//! the frame decoding, the clock translation and the local publish (the body of the zenoh
//! callback, `forward::deliver`, is exactly these). zenoh's own `put` copies the frame into a
//! buffer of its own: its allocations per sample are counted and printed, not asserted.

mod common;

use std::io::Write as _;
use std::sync::Arc;

use funnelrt_bridge::clock::{ClockEstimate, Clocked};
use funnelrt_bridge::forward::{ChannelStats, Outgoing, Polled};
use funnelrt_bridge::wire::{self, MAX_FRAME};
use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_shared::msg::{ControlInput, StateMsg};
use funnelrt_shared::services::{self, IpcThreadsafe, Latest, Sender};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

const SAMPLES: u64 = 200;

fn prefix(test: &str) -> String {
    format!("funnelrt-test/bridge-{test}-{}", std::process::id())
}

#[test]
fn decoding_translating_and_publishing_a_received_frame_allocates_nothing() {
    let prefix = prefix("in");
    let node = services::create_node_of::<IpcThreadsafe>("bridge_alloc_in").unwrap();
    let tx = Sender::<ControlInput, IpcThreadsafe>::open(&node, &prefix).unwrap();
    let reader_node = services::create_node("bridge_alloc_reader").unwrap();
    let rx = Latest::<ControlInput>::open(&reader_node, &prefix).unwrap();
    let hash = wire::type_hash::<ControlInput>();
    let mut input = ControlInput::from_command(&Command::<2>::default());
    let mut buf = [0u8; MAX_FRAME];
    // Warm-up: the first publish and receive may set up lazily.
    let n = wire::encode(&input, hash, &mut buf);
    tx.send(&wire::decode::<ControlInput>(&buf[..n], hash).unwrap())
        .unwrap();
    let _ = rx.newest();
    let before = allocations();
    for k in 0..SAMPLES {
        input.seq = k + 1;
        input.deadline = Nanos(k as i64 * 1_000_000);
        let n = wire::encode(&input, hash, &mut buf);
        let mut msg = wire::decode::<ControlInput>(&buf[..n], hash).unwrap();
        msg.to_local(Nanos(-1_000_000_000_000));
        tx.send(&msg).unwrap();
        let got = rx.newest().unwrap().unwrap();
        assert_eq!(
            got.deadline,
            Nanos(k as i64 * 1_000_000 + 1_000_000_000_000)
        );
    }
    assert_eq!(
        allocations() - before,
        0,
        "allocations in {SAMPLES} samples"
    );
}

#[test]
fn polling_and_encoding_a_local_sample_allocates_nothing_but_zenohs_own_copy() {
    let prefix = prefix("out");
    // A peer with a subscriber, so that every put is routed and written to the link.
    let pair = common::counting_peer(20_000, funnelrt_bridge::forward::key::<StateMsg>(&prefix));
    let node = services::create_node("bridge_alloc_out").unwrap();
    let stats = Arc::new(ChannelStats::default());
    let out = Outgoing::<StateMsg>::open(&node, &pair.bridge, &prefix, stats.clone()).unwrap();
    let writer = Sender::<StateMsg>::open(&node, &prefix).unwrap();
    let mut state = StateMsg::from_measurement::<2, 1>(
        &Measurement::default(),
        &funnelrt_shared::model::Vector::<1>::zeros(),
    );
    writer.send(&state).unwrap();
    assert_eq!(out.poll(), Polled::Sent);
    // Without a new sample a poll receives nothing and allocates nothing.
    let before = allocations();
    for _ in 0..SAMPLES {
        assert_eq!(out.poll(), Polled::Nothing);
    }
    assert_eq!(
        allocations() - before,
        0,
        "allocations in {SAMPLES} empty polls"
    );
    let before = allocations();
    for k in 0..SAMPLES {
        state.seq = k + 1;
        writer.send(&state).unwrap();
        assert_eq!(out.poll(), Polled::Sent);
    }
    let per_sample = (allocations() - before) as f64 / SAMPLES as f64;
    let _ = writeln!(
        std::io::stderr().lock(),
        "bridge allocations: zenoh put of one {}-byte frame: {per_sample:.1} allocations on the \
         calling thread ({} of {} frames at the peer by then: it is connected and routed)",
        wire::HEADER_LEN + size_of::<StateMsg>(),
        pair.received.load(std::sync::atomic::Ordering::Relaxed),
        SAMPLES + 1
    );
    assert_eq!(
        stats.sent.load(std::sync::atomic::Ordering::Relaxed),
        SAMPLES + 1
    );
    // The clock estimate's sample path reads atomics only.
    let clock = ClockEstimate::new(4);
    let before = allocations();
    for _ in 0..SAMPLES {
        assert!(clock.offset().is_none());
    }
    assert_eq!(allocations() - before, 0);
}
