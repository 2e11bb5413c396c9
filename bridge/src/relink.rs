//! Reconnecting at once after a link outage, instead of at TCP's next retransmission.
//!
//! zenoh carries the samples over one TCP connection. Segments sent while the link is down are
//! lost, and Linux retransmits the first after its retransmission timeout (at least 200 ms),
//! doubling at each further loss: a 300 ms outage ends at the 600 ms rung, and nothing gets
//! through before (docs/faults.md, section 7). So each bridge also runs a small UDP probe
//! beside zenoh ([`LinkProbe`]: the connecting side sends a datagram every ping period to the
//! listening side's address at the zenoh port + 1, which echoes it). When the probe answers
//! again while zenoh has been silent for [`crate::report::SILENCE_PINGS`] ping periods, the
//! link is back but zenoh's connection is still waiting for its retransmission timer: the
//! bridge resets it ([`reset_stuck_connections`]), zenoh's transport closes, and its connector
//! opens a new connection at once (zenoh retries a configured peer with no delay when its
//! session closes). Only a connection in retransmission backoff is reset, so the new one is
//! never.

use std::net::{SocketAddr, ToSocketAddrs, UdpSocket};

use funnelrt_shared::time::Nanos;

/// `FRTP`: the bytes of a probe datagram (echoed unchanged).
const PROBE: [u8; 4] = *b"FRTP";

/// The UDP port of the probe beside a zenoh endpoint's TCP port.
pub fn probe_port(zenoh_port: u16) -> u16 {
    zenoh_port.wrapping_add(1)
}

/// The socket address of a zenoh endpoint such as `tcp/10.0.0.1:7447` (its first resolved
/// address), or None for another protocol or a name that does not resolve.
pub fn endpoint_addr(endpoint: &str) -> Option<SocketAddr> {
    let rest = endpoint.strip_prefix("tcp/")?;
    // zenoh endpoints may carry `?config` or `#metadata` after the address.
    let addr = rest.split(['?', '#']).next()?;
    addr.to_socket_addrs().ok()?.next()
}

/// The UDP probe of one bridge: an echo socket on each listen endpoint's address (port + 1)
/// and one socket that pings each connect endpoint's. The echo side also pings the peer it
/// last heard, every round: after an outage the side whose interface went down has lost its
/// neighbour (ARP) entries, and the other side's datagrams wait for address resolution until
/// this side sends something (up to a second: the neighbour's retry timer). Nonblocking;
/// [`Self::tick`] does one round from the bridge's relink thread.
pub struct LinkProbe {
    echo: Vec<(UdpSocket, Option<SocketAddr>)>,
    ping: Option<(UdpSocket, Vec<SocketAddr>)>,
    /// When a probe or an echo was last received (local clock), None before the first.
    heard_at: Option<Nanos>,
}

impl LinkProbe {
    /// Opens the sockets for these zenoh endpoints; an endpoint that is not `tcp/ADDR:PORT`
    /// or whose probe port cannot be bound is left out (the error says which).
    pub fn open(listen: &[String], connect: &[String]) -> (Self, Vec<String>) {
        let mut problems = Vec::new();
        let mut echo = Vec::new();
        for e in listen {
            match endpoint_addr(e) {
                Some(mut a) => {
                    a.set_port(probe_port(a.port()));
                    match UdpSocket::bind(a).and_then(|s| s.set_nonblocking(true).map(|()| s)) {
                        Ok(s) => echo.push((s, None)),
                        Err(err) => problems.push(format!("cannot bind udp {a} for {e}: {err}")),
                    }
                }
                None => problems.push(format!("{e}: not a tcp/ADDR:PORT endpoint")),
            }
        }
        let mut peers = Vec::new();
        for e in connect {
            match endpoint_addr(e) {
                Some(mut a) => {
                    a.set_port(probe_port(a.port()));
                    peers.push(a);
                }
                None => problems.push(format!("{e}: not a tcp/ADDR:PORT endpoint")),
            }
        }
        let ping = match peers.first() {
            None => None,
            Some(first) => {
                let any: SocketAddr = if first.is_ipv4() {
                    "0.0.0.0:0".parse().expect("a literal address")
                } else {
                    "[::]:0".parse().expect("a literal address")
                };
                match UdpSocket::bind(any).and_then(|s| s.set_nonblocking(true).map(|()| s)) {
                    Ok(s) => Some((s, peers)),
                    Err(err) => {
                        problems.push(format!("cannot open a udp socket: {err}"));
                        None
                    }
                }
            }
        };
        (
            Self {
                echo,
                ping,
                heard_at: None,
            },
            problems,
        )
    }

    /// True when the probe has a socket to hear the peer on.
    pub fn is_open(&self) -> bool {
        !self.echo.is_empty() || self.ping.is_some()
    }

    /// One round at local time `now`: echoes every probe received, takes in every echo and
    /// ping, sends one probe to each connect endpoint and to the peer each echo socket last
    /// heard. Bounded: each socket's queue is drained up to a fixed number of datagrams.
    pub fn tick(&mut self, now: Nanos) {
        const MAX_PER_TICK: usize = 64;
        let mut buf = [0u8; 16];
        for (s, peer) in &mut self.echo {
            let mut echoed = false;
            for _ in 0..MAX_PER_TICK {
                match s.recv_from(&mut buf) {
                    Ok((n, from)) => {
                        if buf[..n] == PROBE {
                            self.heard_at = Some(now);
                            *peer = Some(from);
                            echoed = s.send_to(&PROBE, from).is_ok() || echoed;
                        }
                    }
                    Err(_) => break,
                }
            }
            if let (Some(p), false) = (*peer, echoed) {
                let _ = s.send_to(&PROBE, p);
            }
        }
        if let Some((s, peers)) = &self.ping {
            for _ in 0..MAX_PER_TICK {
                match s.recv_from(&mut buf) {
                    Ok((n, from)) if buf[..n] == PROBE && peers.contains(&from) => {
                        self.heard_at = Some(now);
                    }
                    Ok(_) => {}
                    Err(_) => break,
                }
            }
            for p in peers {
                let _ = s.send_to(&PROBE, p);
            }
        }
    }

    /// When the peer's probe or echo was last heard.
    pub fn heard_at(&self) -> Option<Nanos> {
        self.heard_at
    }
}

/// One TCP connection of `/proc/net/tcp{,6}`, the fields [`reset_stuck_connections`] uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct TcpLine {
    /// Local port.
    pub local_port: u16,
    /// Remote port.
    pub remote_port: u16,
    /// State (1: established).
    pub state: u8,
    /// Timer kind (1: retransmission, loss probe or reordering timer; 4: zero-window probe,
    /// also armed by a sender whose own interface refused the segments).
    pub timer: u8,
    /// Retransmissions by timeout since the last acknowledged progress.
    pub retransmits: u32,
    /// Zero-window probes sent without an answer.
    pub probes: u32,
    /// The socket's inode (what `/proc/self/fd/N` links to as `socket:[INODE]`).
    pub inode: u64,
}

const TCP_ESTABLISHED: u8 = 1;
const TIMER_RETRANSMIT: u8 = 1;
const TIMER_PROBE0: u8 = 4;

impl TcpLine {
    /// Parses one line of `/proc/net/tcp` or `tcp6` (None for the header or a line it cannot
    /// read).
    pub fn parse(line: &str) -> Option<Self> {
        let f: Vec<&str> = line.split_whitespace().collect();
        if f.len() < 10 {
            return None;
        }
        let port = |a: &str| u16::from_str_radix(a.rsplit(':').next()?, 16).ok();
        Some(Self {
            local_port: port(f[1])?,
            remote_port: port(f[2])?,
            state: u8::from_str_radix(f[3], 16).ok()?,
            timer: u8::from_str_radix(f[5].split(':').next()?, 16).ok()?,
            retransmits: u32::from_str_radix(f[6], 16).ok()?,
            probes: f[8].parse().ok()?,
            inode: f[9].parse().ok()?,
        })
    }

    /// An established connection to or from one of `ports` that is waiting for a backed-off
    /// timer: its retransmission timer after at least one retransmission by timeout (stuck
    /// behind a loss), or its probe timer after at least one unanswered probe (the side whose
    /// interface went down: its segments were refused, not sent).
    pub fn is_stuck_on(&self, ports: &[u16]) -> bool {
        let backing_off = (self.timer == TIMER_RETRANSMIT && self.retransmits >= 1)
            || (self.timer == TIMER_PROBE0 && self.probes >= 1);
        self.state == TCP_ESTABLISHED
            && backing_off
            && (ports.contains(&self.local_port) || ports.contains(&self.remote_port))
    }
}

/// Resets this process's TCP connections to or from `ports` that are stuck in retransmission
/// backoff ([`TcpLine::is_stuck_on`]): `SO_LINGER` zero, then `shutdown(2)`, so that zenoh
/// reads the end of its link, drops it, and the close sends a reset to the peer (whose end of
/// the connection closes too). Returns how many were reset.
pub fn reset_stuck_connections(ports: &[u16]) -> usize {
    let mut stuck = Vec::new();
    for table in ["/proc/net/tcp", "/proc/net/tcp6"] {
        if let Ok(text) = std::fs::read_to_string(table) {
            stuck.extend(
                text.lines()
                    .filter_map(TcpLine::parse)
                    .filter(|l| l.is_stuck_on(ports))
                    .map(|l| l.inode),
            );
        }
    }
    if stuck.is_empty() {
        return 0;
    }
    let Ok(fds) = std::fs::read_dir("/proc/self/fd") else {
        return 0;
    };
    let mut reset = 0;
    for entry in fds.flatten() {
        let Some(fd) = entry
            .file_name()
            .to_str()
            .and_then(|n| n.parse::<i32>().ok())
        else {
            continue;
        };
        let Ok(link) = std::fs::read_link(entry.path()) else {
            continue;
        };
        let inode = link
            .to_str()
            .and_then(|l| l.strip_prefix("socket:["))
            .and_then(|l| l.strip_suffix(']'))
            .and_then(|l| l.parse::<u64>().ok());
        if inode.is_some_and(|i| stuck.contains(&i)) && reset_socket(fd, inode.unwrap_or(0)) {
            reset += 1;
        }
    }
    reset
}

/// Resets socket `fd` if it still is the socket `inode` (the fd may have been closed and
/// reused since `/proc/self/fd` was read).
fn reset_socket(fd: i32, inode: u64) -> bool {
    // SAFETY: fstat writes into a zeroed stat we own; a closed fd only makes it fail.
    let mut st: libc::stat = unsafe { std::mem::zeroed() };
    if unsafe { libc::fstat(fd, &mut st) } != 0 || st.st_ino != inode {
        return false;
    }
    let linger = libc::linger {
        l_onoff: 1,
        l_linger: 0,
    };
    // SAFETY: a valid pointer to a linger of the size passed; the fd is a socket (checked by
    // its inode above). Neither call closes the fd: zenoh still owns it and closes it.
    unsafe {
        libc::setsockopt(
            fd,
            libc::SOL_SOCKET,
            libc::SO_LINGER,
            (&linger as *const libc::linger).cast(),
            std::mem::size_of::<libc::linger>() as libc::socklen_t,
        );
        libc::shutdown(fd, libc::SHUT_RDWR) == 0
    }
}

/// The decision of one bridge, once per ping period: the probe heard within
/// [`Relink::FRESH_PINGS`] ping periods, zenoh silent for more than
/// [`crate::report::SILENCE_PINGS`], and no attempt in the last `SILENCE_PINGS`: reset the
/// connections stuck in retransmission backoff.
pub struct Relink {
    probe: LinkProbe,
    ports: Vec<u16>,
    ping_period: Nanos,
    last_reset: Option<Nanos>,
    /// Connections reset over the run.
    pub resets: u64,
    /// Times the decision was taken (a reset tried, whether or not a connection was stuck).
    pub attempts: u64,
}

impl Relink {
    /// Ping periods within which the probe must have been heard.
    pub const FRESH_PINGS: i64 = 2;

    /// The probe and the zenoh ports of these endpoints; problems opening the probe are
    /// returned for the bridge to say.
    pub fn new(listen: &[String], connect: &[String], ping_period: Nanos) -> (Self, Vec<String>) {
        let (probe, problems) = LinkProbe::open(listen, connect);
        let ports = listen
            .iter()
            .chain(connect)
            .filter_map(|e| endpoint_addr(e))
            .map(|a| a.port())
            .collect();
        let relink = Self {
            probe,
            ports,
            ping_period,
            last_reset: None,
            resets: 0,
            attempts: 0,
        };
        (relink, problems)
    }

    /// True when the probe works on at least one endpoint.
    pub fn is_active(&self) -> bool {
        self.probe.is_open()
    }

    /// One round at `now`, zenoh having last carried a message from the peer at
    /// `zenoh_heard_at`: runs the probe and resets a stuck connection when the link answers
    /// and zenoh does not. Returns `Some(silence, resets)` when it reset at least one.
    pub fn tick(&mut self, now: Nanos, zenoh_heard_at: Option<Nanos>) -> Option<(Nanos, usize)> {
        self.probe.tick(now);
        let p = self.ping_period.0;
        let silence = Nanos(now.0 - zenoh_heard_at?.0);
        let probe_fresh = self
            .probe
            .heard_at()
            .is_some_and(|h| now.0 - h.0 <= Self::FRESH_PINGS * p);
        let held_off = self
            .last_reset
            .is_some_and(|r| now.0 - r.0 <= crate::report::SILENCE_PINGS * p);
        if silence.0 <= crate::report::SILENCE_PINGS * p || !probe_fresh || held_off {
            return None;
        }
        let n = reset_stuck_connections(&self.ports);
        self.attempts += 1;
        self.last_reset = Some(now);
        self.resets += n as u64;
        (n > 0).then_some((silence, n))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_proc_net_tcp_line_in_retransmission_backoff_is_stuck_on_its_port() {
        // Local 10.213.0.2:60578 (ECA2), remote 10.213.0.1:7447 (1D17), established, timer 1,
        // two retransmissions, inode 987654.
        let line = "   3: 0200D50A:ECA2 0100D50A:1D17 01 00013BEC:00000000 01:00000031 00000002     0        0 987654 2 0000000000000000 20 4 30 10 -1";
        let l = TcpLine::parse(line).expect("parses");
        assert_eq!(
            l,
            TcpLine {
                local_port: 0xECA2,
                remote_port: 7447,
                state: 1,
                timer: 1,
                retransmits: 2,
                probes: 0,
                inode: 987654,
            }
        );
        assert!(l.is_stuck_on(&[7447]));
        assert!(!l.is_stuck_on(&[7448]));
        let healthy = TcpLine {
            retransmits: 0,
            ..l
        };
        assert!(!healthy.is_stuck_on(&[7447]), "no retransmission yet");
        let idle = TcpLine { timer: 0, ..l };
        assert!(!idle.is_stuck_on(&[7447]), "no timer pending");
        // The side whose interface is down: probe timer, one probe out (as measured).
        let refused = TcpLine::parse(
            "   1: 0100D50A:1D17 0200D50A:B7E0 01 000185D1:00000000 04:00000024 00000000     0        1 1549053 2 0000000035c2e75c 20 4 1 141 -1",
        )
        .expect("parses");
        assert!(refused.is_stuck_on(&[7447]));
        assert!(
            !TcpLine {
                probes: 0,
                ..refused
            }
            .is_stuck_on(&[7447]),
            "a first probe not yet sent"
        );
        assert!(TcpLine::parse("  sl  local_address rem_address   st tx_queue").is_none());
    }

    #[test]
    fn endpoints_give_their_address_and_the_probe_the_next_port() {
        let a = endpoint_addr("tcp/10.213.0.1:7447").expect("an address");
        assert_eq!(a, "10.213.0.1:7447".parse().unwrap());
        assert_eq!(probe_port(a.port()), 7448);
        assert!(endpoint_addr("udp/10.0.0.1:7447").is_none());
        assert!(endpoint_addr("tcp/10.0.0.1:7447#iface=veth0").is_some());
    }

    #[test]
    fn a_reset_socket_reads_its_end_and_only_the_socket_of_that_inode_is_reset() {
        use std::io::Read as _;
        use std::os::fd::AsRawFd as _;
        let listener = std::net::TcpListener::bind("127.0.0.1:0").expect("a loopback listener");
        let mut client =
            std::net::TcpStream::connect(listener.local_addr().unwrap()).expect("connects");
        let (_server, _) = listener.accept().expect("accepts");
        let fd = client.as_raw_fd();
        // SAFETY: as in reset_socket.
        let mut st: libc::stat = unsafe { std::mem::zeroed() };
        assert_eq!(unsafe { libc::fstat(fd, &mut st) }, 0);
        assert!(
            !reset_socket(fd, st.st_ino + 1),
            "another inode is left alone"
        );
        assert!(reset_socket(fd, st.st_ino));
        // What zenoh's reader sees: the end of the stream at once (it then drops its link).
        client
            .set_read_timeout(Some(std::time::Duration::from_secs(5)))
            .unwrap();
        let mut buf = [0u8; 8];
        assert_eq!(client.read(&mut buf).expect("a read"), 0);
    }

    #[test]
    fn the_probe_hears_its_echo_over_loopback() {
        // Port 0 is not usable for a listen endpoint's probe (port + 1 = 1 needs root and may
        // be taken), so find a free pair by binding the echo first.
        let mut found = None;
        for port in (40_000u16..40_200).step_by(2) {
            let listen = vec![format!("tcp/127.0.0.1:{port}")];
            let (p, problems) = LinkProbe::open(&listen, &[]);
            if problems.is_empty() {
                found = Some((port, p));
                break;
            }
        }
        let (port, mut echo) = found.expect("a free udp port on loopback");
        let (mut ping, problems) = LinkProbe::open(&[], &[format!("tcp/127.0.0.1:{port}")]);
        assert!(problems.is_empty(), "{problems:?}");
        let deadline = std::time::Instant::now() + std::time::Duration::from_secs(5);
        let mut t = 0;
        while ping.heard_at().is_none() && std::time::Instant::now() < deadline {
            t += 1;
            ping.tick(Nanos(t));
            std::thread::sleep(std::time::Duration::from_millis(1));
            echo.tick(Nanos(t));
            std::thread::sleep(std::time::Duration::from_millis(1));
        }
        assert!(echo.heard_at().is_some(), "the echo side heard no probe");
        assert!(ping.heard_at().is_some(), "the pinging side heard no echo");
    }
}
