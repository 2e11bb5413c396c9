//! `rtt_uds` and `rtt_uds_spin`: what a user would otherwise write. A Unix-domain stream
//! socket between the two pinned processes carries the same payload sizes as funnelrt's
//! state and input messages: blocking `read`/`write`, or non-blocking receives polled in a
//! busy loop (the fair comparison for busy-polling funnelrt).

use std::io::{ErrorKind, Read, Write};
use std::os::unix::net::{UnixListener, UnixStream};

use hdrhistogram::Histogram;

use crate::stats::{self, Row};
use crate::sys::{self, Peer};
use crate::{RowSpec, payload};

/// How each side receives.
#[derive(Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Blocking `read`: the thread sleeps in the kernel until data arrives.
    Block,
    /// Non-blocking `read` polled in a busy loop.
    Spin,
}

impl Mode {
    fn arg(self) -> &'static str {
        match self {
            Mode::Block => "block",
            Mode::Spin => "spin",
        }
    }

    /// Parses the peer's `--mode` argument.
    pub fn parse(s: &str) -> Result<Self, String> {
        match s {
            "block" => Ok(Mode::Block),
            "spin" => Ok(Mode::Spin),
            _ => Err(format!("--mode {s}: expected block or spin")),
        }
    }
}

/// The measuring side on `spec.ping_core`; the peer runs [`pong`].
pub fn run(spec: &RowSpec, mode: Mode) -> Result<Row, String> {
    let path = format!("/tmp/{}-uds.sock", sys::run_tag());
    let _ = std::fs::remove_file(&path);
    let listener = UnixListener::bind(&path).map_err(|e| format!("{path}: {e}"))?;
    let peer = Peer::spawn(
        "uds-pong",
        &spec.peer_args(&[("--path", &path), ("--mode", mode.arg())]),
    )?;
    let stream = accept(&listener, spec);
    let _ = std::fs::remove_file(&path);
    let hist = measure(stream?, spec, mode)?; // dropping the stream tells the peer to exit
    peer.finish(spec.exit_limit())?;
    let name = match mode {
        Mode::Block => "rtt_uds",
        Mode::Spin => "rtt_uds_spin",
    };
    Ok(Row::new(name, hist, spec.policy.clone()).with(
        "payload_bytes",
        format!("{}/{}", payload::STATE_BYTES, payload::INPUT_BYTES),
    ))
}

fn accept(listener: &UnixListener, spec: &RowSpec) -> Result<UnixStream, String> {
    listener.set_nonblocking(true).map_err(|e| e.to_string())?;
    let by = sys::now_ns() + spec.connect_ns();
    loop {
        match listener.accept() {
            Ok((s, _)) => {
                s.set_nonblocking(false).map_err(|e| e.to_string())?;
                return Ok(s);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock && sys::now_ns() < by => {
                std::thread::sleep(std::time::Duration::from_millis(2))
            }
            Err(e) => return Err(format!("uds peer did not connect: {e}")),
        }
    }
}

/// Sends all of `buf`; in spin mode a full socket buffer is polled, never slept on.
fn send(s: &mut UnixStream, buf: &[u8], timeout_at: i64) -> Result<(), String> {
    let mut off = 0;
    while off < buf.len() {
        match s.write(&buf[off..]) {
            Ok(0) => return Err("uds peer closed".into()),
            Ok(n) => off += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                if sys::now_ns() > timeout_at {
                    return Err("uds send timed out".into());
                }
                std::hint::spin_loop();
            }
            Err(e) => return Err(format!("uds send: {e}")),
        }
    }
    Ok(())
}

/// Receives exactly `buf.len()` bytes; returns false when the peer closed before any byte.
fn recv(s: &mut UnixStream, buf: &mut [u8], timeout_at: i64) -> Result<bool, String> {
    let mut off = 0;
    while off < buf.len() {
        match s.read(&mut buf[off..]) {
            Ok(0) if off == 0 => return Ok(false),
            Ok(0) => return Err("uds peer closed mid-message".into()),
            Ok(n) => off += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                if sys::now_ns() > timeout_at {
                    return Err("uds receive timed out".into());
                }
                std::hint::spin_loop();
            }
            Err(e) => return Err(format!("uds receive: {e}")),
        }
    }
    Ok(true)
}

fn configure(s: &UnixStream, mode: Mode, spec_timeout_ns: i64) -> Result<(), String> {
    s.set_nonblocking(mode == Mode::Spin)
        .map_err(|e| e.to_string())?;
    // Blocking reads are bounded too, so that a dead peer cannot hang the bench.
    let t = std::time::Duration::from_nanos(spec_timeout_ns as u64);
    s.set_read_timeout(Some(t)).map_err(|e| e.to_string())
}

fn measure(mut s: UnixStream, spec: &RowSpec, mode: Mode) -> Result<Histogram<u64>, String> {
    configure(&s, mode, spec.reply_timeout_ns())?;
    let mut state = [0u8; payload::STATE_BYTES];
    let mut input = [0u8; payload::INPUT_BYTES];
    let mut hist = stats::histogram();
    let warm_until = sys::now_ns() + spec.warmup_ns();
    let end = warm_until + spec.measure_ns();
    let mut seq = 0u64;
    loop {
        seq += 1;
        state[..8].copy_from_slice(&seq.to_le_bytes());
        let t0 = sys::now_ns();
        let timeout_at = t0 + spec.reply_timeout_ns();
        send(&mut s, &state, timeout_at)?;
        if !recv(&mut s, &mut input, timeout_at)? {
            return Err("uds peer closed".into());
        }
        let t1 = sys::now_ns();
        if input[..8] != state[..8] {
            return Err(format!("uds reply out of order at seq {seq}"));
        }
        if t0 >= warm_until {
            stats::record(&mut hist, t1 - t0);
        }
        if t1 > end {
            return Ok(hist);
        }
    }
}

/// The echoing side: answers every state-sized message with an input-sized one carrying the
/// same sequence number, until the measuring side closes or `limit_ns` passes.
pub fn pong(path: &str, mode: Mode, limit_ns: i64, reply_timeout_ns: i64) -> Result<(), String> {
    let mut s = UnixStream::connect(path).map_err(|e| format!("{path}: {e}"))?;
    configure(&s, mode, reply_timeout_ns)?;
    let mut state = [0u8; payload::STATE_BYTES];
    let mut input = [0u8; payload::INPUT_BYTES];
    let end = sys::now_ns() + limit_ns;
    loop {
        if !recv(&mut s, &mut state, end)? {
            return Ok(());
        }
        input[..8].copy_from_slice(&state[..8]);
        send(&mut s, &input, end)?;
    }
}
