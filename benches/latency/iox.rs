//! `rtt_iceoryx2_spin`: the transport alone. The same two pinned processes bounce plain byte
//! arrays of the sizes of funnelrt's state and input messages through two iceoryx2 0.9.3
//! publish-subscribe services configured as funnelrt's (history 1, buffer 1, safe overflow),
//! busy polling `receive()`, with no control work. funnelrt's own round trip minus this row is
//! what funnelrt's framing and control work cost on top of the transport.

use hdrhistogram::Histogram;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

use crate::stats::{self, Row};
use crate::sys::{self, Peer};
use crate::{RowSpec, payload};

/// State-sized payload; element 0 carries the sequence number.
type StateBlob = [u64; payload::STATE_BYTES / 8];
/// Input-sized payload; element 0 echoes the sequence number.
type InputBlob = [u64; payload::INPUT_BYTES / 8];
/// The sequence number that tells the peer to exit.
const STOP: u64 = u64::MAX;

fn err(e: impl core::fmt::Debug) -> String {
    format!("iceoryx2: {e:?}")
}

type Ports<S, R> = (
    Node<ipc::Service>,
    Publisher<ipc::Service, S, ()>,
    Subscriber<ipc::Service, R, ()>,
);

/// Opens one publish-subscribe service of `T` with funnelrt's settings (latest value).
fn service<T>(
    node: &Node<ipc::Service>,
    name: &str,
) -> Result<
    iceoryx2::service::port_factory::publish_subscribe::PortFactory<ipc::Service, T, ()>,
    String,
>
where
    T: ZeroCopySend + core::fmt::Debug + Copy + 'static,
{
    node.service_builder(&ServiceName::new(name).map_err(err)?)
        .publish_subscribe::<T>()
        .history_size(1)
        .subscriber_max_buffer_size(1)
        .enable_safe_overflow(true)
        .open_or_create()
        .map_err(err)
}

/// Opens both services under `tag` and the ports of one side: publish `S`, subscribe `R`.
fn open<S, R>(tag: &str, node: &str, out: &str, inp: &str) -> Result<Ports<S, R>, String>
where
    S: ZeroCopySend + core::fmt::Debug + Copy + 'static,
    R: ZeroCopySend + core::fmt::Debug + Copy + 'static,
{
    set_log_level(LogLevel::Error);
    let node = NodeBuilder::new()
        .name(&NodeName::new(node).map_err(err)?)
        .create::<ipc::Service>()
        .map_err(err)?;
    let svc_out = service::<S>(&node, &format!("{tag}/iox/{out}"))?;
    let svc_in = service::<R>(&node, &format!("{tag}/iox/{inp}"))?;
    let publisher = svc_out.publisher_builder().create().map_err(err)?;
    let subscriber = svc_in
        .subscriber_builder()
        .buffer_size(1)
        .create()
        .map_err(err)?;
    Ok((node, publisher, subscriber))
}

/// The measuring side on `spec.ping_core`; the peer runs [`pong`].
pub fn run(spec: &RowSpec) -> Result<Row, String> {
    let tag = sys::run_tag();
    let (_node, tx, rx) = open::<StateBlob, InputBlob>(&tag, "bench_ping", "state", "input")?;
    let peer = Peer::spawn("iox-pong", &spec.peer_args(&[("--path", &tag)]))?;
    let result = measure(&tx, &rx, spec);
    let mut stop = [0u64; payload::STATE_BYTES / 8];
    stop[0] = STOP;
    let _ = tx.send_copy(stop);
    let hist = result?;
    peer.finish(spec.exit_limit())?;
    Ok(
        Row::new("rtt_iceoryx2_spin", hist, spec.policy.clone()).with(
            "payload_bytes",
            format!("{}/{}", payload::STATE_BYTES, payload::INPUT_BYTES),
        ),
    )
}

/// Sends `seq` and busy-polls for its echo until `timeout_at`; false on timeout.
fn bounce(
    tx: &Publisher<ipc::Service, StateBlob, ()>,
    rx: &Subscriber<ipc::Service, InputBlob, ()>,
    msg: &mut StateBlob,
    seq: u64,
    timeout_at: i64,
) -> Result<bool, String> {
    msg[0] = seq;
    tx.send_copy(*msg).map_err(err)?;
    loop {
        if let Some(s) = rx.receive().map_err(err)? {
            let input: InputBlob = std::hint::black_box(*s.payload());
            if input[0] == seq {
                return Ok(true);
            }
        } else if sys::now_ns() > timeout_at {
            return Ok(false);
        }
    }
}

fn measure(
    tx: &Publisher<ipc::Service, StateBlob, ()>,
    rx: &Subscriber<ipc::Service, InputBlob, ()>,
    spec: &RowSpec,
) -> Result<Histogram<u64>, String> {
    let mut msg = [0u64; payload::STATE_BYTES / 8];
    let mut seq = 0u64;
    // Connect: resend until the first echo arrives (the peer's subscriber may attach late).
    let connect_by = sys::now_ns() + spec.connect_ns();
    loop {
        seq += 1;
        if bounce(tx, rx, &mut msg, seq, sys::now_ns() + 2_000_000)? {
            break;
        }
        if sys::now_ns() > connect_by {
            return Err("iceoryx2 peer never answered".into());
        }
    }
    let mut hist = stats::histogram();
    let warm_until = sys::now_ns() + spec.warmup_ns();
    let end = warm_until + spec.measure_ns();
    loop {
        seq += 1;
        let t0 = sys::now_ns();
        if !bounce(tx, rx, &mut msg, seq, t0 + spec.reply_timeout_ns())? {
            return Err(format!("iceoryx2 peer stopped answering at seq {seq}"));
        }
        let t1 = sys::now_ns();
        if t0 >= warm_until {
            stats::record(&mut hist, t1 - t0);
        }
        if t1 > end {
            return Ok(hist);
        }
    }
}

/// The echoing side: answers every state blob with an input blob carrying its sequence number.
pub fn pong(tag: &str, limit_ns: i64) -> Result<(), String> {
    let (_node, tx, rx) = open::<InputBlob, StateBlob>(tag, "bench_pong", "input", "state")?;
    let mut reply = [0u64; payload::INPUT_BYTES / 8];
    let end = sys::now_ns() + limit_ns;
    let mut polls = 0u32;
    loop {
        if let Some(s) = rx.receive().map_err(err)? {
            let state: StateBlob = std::hint::black_box(*s.payload());
            drop(s);
            let seq = state[0];
            if seq == STOP {
                return Ok(());
            }
            reply[0] = seq;
            tx.send_copy(reply).map_err(err)?;
        } else {
            polls = polls.wrapping_add(1);
            if polls.is_multiple_of(256) && sys::now_ns() > end {
                return Err("iceoryx2 pong reached its time limit".into());
            }
        }
    }
}
