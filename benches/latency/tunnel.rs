//! `rtt_funnelrt_tunnel` and `rtt_udp`: the round trip across a network link, on two test
//! hosts built as `funnelrt run --two-hosts` builds them (network namespaces joined by a veth
//! pair, each with its own /dev/shm and iceoryx2 root; `funnelrt::run::hosts`).
//!
//! `rtt_funnelrt_tunnel`: plant state → plant host's bridge → zenoh → controller host's
//! bridge → controller (the whole cycle, answering each new state at once, busy polling as in
//! `rtt_funnelrt_spin`) → input back the same way, measured by the plant side on the plant
//! host. `rtt_udp`: a plain UDP ping-pong over an identical link, blocking `recv`, a message of
//! `StateMsg`'s size out and one of `ControlInput`'s size back. Each row builds its own pair
//! of hosts per segment; both measuring sides run as processes on their hosts and hand their
//! samples back in a file (value and count per line).

use std::io::{BufRead as _, Write as _};
use std::net::UdpSocket;
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use funnelrt::run::hosts::{Hosts, Side};
use hdrhistogram::Histogram;

use crate::RowSpec;
use crate::stats::{self, Row};
use crate::sys;

/// UDP port of the pong peer on the controller host.
const UDP_PORT: u16 = 7600;

/// Lets `cmd`'s process run on every core: the measuring process is pinned to core 0 and its
/// children would inherit that.
fn unpinned(cmd: &mut Command) {
    // SAFETY: `unpin` only calls sched_setaffinity, which is async-signal-safe.
    unsafe {
        use std::os::unix::process::CommandExt;
        cmd.pre_exec(|| {
            sys::unpin();
            Ok(())
        });
    }
}

/// `current_exe --role ROLE ARGS..` as a command for a host, unpinned, output to stderr.
fn peer(role: &str, args: &[String]) -> Result<Command, String> {
    let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
    let mut cmd = Command::new(exe);
    unpinned(&mut cmd);
    cmd.arg("--role").arg(role).args(args);
    cmd.stdout(Stdio::null()).stderr(Stdio::inherit());
    Ok(cmd)
}

/// `funnelrt bridge` for `role` on a run's `prefix`, meeting at `endpoint`, all its threads on
/// `core`: the core its host's process is not on, as on a host with a core for the bridge
/// (docs/deployment.md). On the controller's host that lets zenoh's thread wait for the
/// answer to a state without holding off the controller (`bridge/src/answer.rs`).
fn bridge(role: &str, prefix: &str, endpoint: &str, core: usize) -> Command {
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_funnelrt"));
    unpinned(&mut cmd);
    cmd.args(["bridge", "--role", role, "--services", prefix]);
    cmd.args(["--core", &core.to_string()]);
    cmd.args([
        if role == "controller" {
            "--listen"
        } else {
            "--connect"
        },
        endpoint,
    ]);
    cmd.stdout(Stdio::null()).stderr(Stdio::inherit());
    cmd
}

/// Children killed when dropped.
struct Children(Vec<Child>);

impl Drop for Children {
    fn drop(&mut self) {
        for c in &mut self.0 {
            // SAFETY: signalling our own child by pid.
            unsafe { libc::kill(c.id() as libc::pid_t, libc::SIGTERM) };
        }
        for c in &mut self.0 {
            let t = std::time::Instant::now();
            while matches!(c.try_wait(), Ok(None)) && t.elapsed() < Duration::from_secs(3) {
                std::thread::sleep(Duration::from_millis(5));
            }
            let _ = c.kill();
            let _ = c.wait();
        }
    }
}

/// The measuring peer's arguments: timing of the row and the samples file.
fn ping_args(spec: &RowSpec, core: usize, path: &str, out: &str) -> Vec<String> {
    let limit = spec.warmup_ms + spec.measure_ms + 20_000;
    [
        ("--core", core.to_string()),
        ("--limit-ms", limit.to_string()),
        ("--path", path.to_string()),
        ("--out", out.to_string()),
        ("--warmup-ms", spec.warmup_ms.to_string()),
        ("--measure-ms", spec.measure_ms.to_string()),
    ]
    .into_iter()
    .flat_map(|(k, v)| [k.to_string(), v])
    .collect()
}

/// Waits (bounded) for the measuring peer and reads its samples.
fn collect(
    mut ping: Child,
    out: &std::path::Path,
    spec: &RowSpec,
) -> Result<Histogram<u64>, String> {
    let limit = Duration::from_millis(spec.warmup_ms + spec.measure_ms + 30_000);
    let t = std::time::Instant::now();
    let status = loop {
        if let Some(st) = ping.try_wait().map_err(|e| e.to_string())? {
            break st;
        }
        if t.elapsed() > limit {
            let _ = ping.kill();
            let _ = ping.wait();
            return Err("the measuring peer did not finish in time".into());
        }
        std::thread::sleep(Duration::from_millis(10));
    };
    if !status.success() {
        return Err(format!("the measuring peer exited with {status}"));
    }
    let file = std::fs::File::open(out).map_err(|e| format!("{}: {e}", out.display()))?;
    let mut h = stats::histogram();
    for line in std::io::BufReader::new(file).lines() {
        let line = line.map_err(|e| e.to_string())?;
        let mut it = line.split_whitespace().map(|v| v.parse::<u64>());
        if let (Some(Ok(v)), Some(Ok(n))) = (it.next(), it.next()) {
            h.saturating_record_n(v, n);
        }
    }
    let _ = std::fs::remove_file(out);
    Ok(h)
}

/// Writes the recorded values of `h` as `value count` lines.
pub fn write_samples(h: &Histogram<u64>, out: &str) -> Result<(), String> {
    let mut f =
        std::io::BufWriter::new(std::fs::File::create(out).map_err(|e| format!("{out}: {e}"))?);
    for v in h.iter_recorded() {
        writeln!(f, "{} {}", v.value_iterated_to(), v.count_at_value())
            .map_err(|e| e.to_string())?;
    }
    f.flush().map_err(|e| e.to_string())
}

fn samples_file(name: &str) -> std::path::PathBuf {
    std::env::temp_dir().join(format!("{}-{name}.samples", sys::run_tag()))
}

/// Runs the measuring peer `role` on the plant host against `path` and returns its samples.
fn measure_on(
    hosts: &mut Hosts,
    role: &str,
    path: &str,
    spec: &RowSpec,
) -> Result<Histogram<u64>, String> {
    let out = samples_file(role);
    let args = ping_args(spec, spec.ping_core, path, out.to_str().unwrap_or_default());
    let ping = hosts
        .spawn(Side::Plant, peer(role, &args)?, role)
        .map_err(|e| e.to_string())?;
    collect(ping, &out, spec)
}

/// `rtt_udp`.
pub fn udp(spec: &RowSpec) -> Result<Row, String> {
    let mut hosts = Hosts::create().map_err(|e| e.to_string())?;
    let addr = format!("{}:{UDP_PORT}", hosts.controller_addr());
    let pong_args = [
        "--core".to_string(),
        spec.peer_core.to_string(),
        "--limit-ms".to_string(),
        (spec.warmup_ms + spec.measure_ms + 20_000).to_string(),
        "--path".to_string(),
        addr.clone(),
    ];
    let pong = hosts
        .spawn(Side::Controller, peer("udp-pong", &pong_args)?, "udp pong")
        .map_err(|e| e.to_string())?;
    let _children = Children(vec![pong]);
    let h = measure_on(&mut hosts, "udp-ping", &addr, spec)?;
    let cores = format!("ping {}, pong {}", spec.ping_core, spec.peer_core);
    Ok(Row::new("rtt_udp", h, spec.policy.clone())
        .with("link", "veth pair between two network namespaces")
        .with("cores", cores)
        .with("payload_bytes", crate::payload::sizes()))
}

/// `rtt_funnelrt_tunnel`.
pub fn tunnel(spec: &RowSpec) -> Result<Row, String> {
    let mut hosts = Hosts::create().map_err(|e| e.to_string())?;
    let prefix = format!("{}/tunnel", sys::run_tag());
    let endpoint = hosts.endpoint();
    let spawn = |hosts: &mut Hosts, side, cmd, what| {
        hosts.spawn(side, cmd, what).map_err(|e| e.to_string())
    };
    let mut children = Children(Vec::new());
    children.0.push(spawn(
        &mut hosts,
        Side::Controller,
        bridge("controller", &prefix, &endpoint, spec.ping_core),
        "bridge",
    )?);
    children.0.push(spawn(
        &mut hosts,
        Side::Plant,
        bridge("plant", &prefix, &endpoint, spec.peer_core),
        "bridge",
    )?);
    let ctrl_args = spec.peer_args(&[("--path", &prefix), ("--mode", "spin")]);
    children.0.push(spawn(
        &mut hosts,
        Side::Controller,
        peer("funnelrt-controller", &ctrl_args)?,
        "controller peer",
    )?);
    let h = measure_on(&mut hosts, "tunnel-ping", &prefix, spec)?;
    drop(children);
    let policy = crate::stats::Policy(format!(
        "{}; bridges SCHED_FIFO 85, poll threads 70",
        spec.policy.0
    ));
    let cores = format!(
        "plant {}, controller {}, plant's bridge {}, controller's bridge {}",
        spec.ping_core, spec.peer_core, spec.peer_core, spec.ping_core
    );
    Ok(Row::new("rtt_funnelrt_tunnel", h, policy)
        .with(
            "link",
            "veth pair between two network namespaces, zenoh tcp, two funnelrt bridges",
        )
        .with("cores", cores)
        .with("payload_bytes", crate::payload::sizes()))
}

/// The UDP pong peer: answers every datagram with an input-sized one until SIGTERM or the limit.
pub fn udp_pong(addr: &str, limit_ns: i64) -> Result<(), String> {
    funnelrt_shared::realtime::install_termination_handler().map_err(|e| e.to_string())?;
    let sock = UdpSocket::bind(addr).map_err(|e| format!("bind {addr}: {e}"))?;
    sock.set_read_timeout(Some(Duration::from_millis(100)))
        .map_err(|e| e.to_string())?;
    let end = sys::now_ns() + limit_ns;
    let mut buf = [0u8; 2048];
    let reply = [0u8; crate::payload::INPUT_BYTES];
    while !funnelrt_shared::realtime::termination_requested() && sys::now_ns() < end {
        if let Ok((n, from)) = sock.recv_from(&mut buf) {
            let mut r = reply;
            r[..8.min(n)].copy_from_slice(&buf[..8.min(n)]);
            let _ = sock.send_to(&r, from);
        }
    }
    Ok(())
}

/// The UDP measuring peer: state-sized pings, one at a time, blocking receive.
pub fn udp_ping(addr: &str, warmup_ms: u64, measure_ms: u64, out: &str) -> Result<(), String> {
    let sock = UdpSocket::bind("0.0.0.0:0").map_err(|e| e.to_string())?;
    sock.connect(addr)
        .map_err(|e| format!("connect {addr}: {e}"))?;
    sock.set_read_timeout(Some(Duration::from_millis(200)))
        .map_err(|e| e.to_string())?;
    let mut msg = [0u8; crate::payload::STATE_BYTES];
    let mut buf = [0u8; 2048];
    let mut h = stats::histogram();
    let connect_by = sys::now_ns() + 5_000_000_000;
    let mut seq: u64 = 0;
    // Until the pong answers.
    loop {
        seq += 1;
        msg[..8].copy_from_slice(&seq.to_le_bytes());
        let _ = sock.send(&msg);
        if sock.recv(&mut buf).is_ok() {
            break;
        }
        if sys::now_ns() > connect_by {
            return Err("the UDP pong never answered".into());
        }
    }
    let warm_until = sys::now_ns() + warmup_ms as i64 * 1_000_000;
    let end = warm_until + measure_ms as i64 * 1_000_000;
    loop {
        seq += 1;
        msg[..8].copy_from_slice(&seq.to_le_bytes());
        let t0 = sys::now_ns();
        sock.send(&msg).map_err(|e| e.to_string())?;
        loop {
            let n = sock
                .recv(&mut buf)
                .map_err(|e| format!("no reply to {seq}: {e}"))?;
            if n >= 8 && buf[..8] == seq.to_le_bytes() {
                break;
            }
        }
        let t1 = sys::now_ns();
        if t0 >= warm_until {
            stats::record(&mut h, t1 - t0);
        }
        if t1 > end {
            break;
        }
    }
    write_samples(&h, out)
}
