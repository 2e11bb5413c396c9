//! Bridges that share one stderr (as the two bridges of `funnelrt run --two-hosts` share the
//! launcher's) leave whole lines, each naming its bridge: every line is written in one write(2)
//! (issue 28: the two bridges' last lines came out interleaved). The bridges' stderr here is a
//! `SOCK_SEQPACKET` socket, which keeps each write(2) as one record, so a line written in
//! pieces is seen as such on every run, not only when two bridges happen to race.

mod common;

use std::os::fd::{AsRawFd as _, FromRawFd as _, OwnedFd};
use std::process::{Command, Stdio};
use std::time::Duration;

/// A connected pair of `SOCK_SEQPACKET` sockets: (read end, write end).
fn record_pair() -> (OwnedFd, OwnedFd) {
    let mut fds = [0; 2];
    // SAFETY: plain syscall writing two descriptors into `fds`.
    let r = unsafe {
        libc::socketpair(
            libc::AF_UNIX,
            libc::SOCK_SEQPACKET | libc::SOCK_CLOEXEC,
            0,
            fds.as_mut_ptr(),
        )
    };
    assert_eq!(r, 0, "socketpair(2)");
    // SAFETY: both descriptors were just created and are owned here alone.
    unsafe { (OwnedFd::from_raw_fd(fds[0]), OwnedFd::from_raw_fd(fds[1])) }
}

/// Every record (one write(2) of a writer) until all writers closed their ends.
fn records(read: &OwnedFd) -> Vec<String> {
    let mut out = Vec::new();
    let mut buf = vec![0u8; 1 << 16];
    loop {
        // SAFETY: `buf` is valid for `buf.len()` bytes; the descriptor is open.
        let n = unsafe { libc::recv(read.as_raw_fd(), buf.as_mut_ptr().cast(), buf.len(), 0) };
        assert!(n >= 0, "recv: {}", std::io::Error::last_os_error());
        if n == 0 {
            return out;
        }
        out.push(String::from_utf8_lossy(&buf[..n as usize]).into_owned());
    }
}

/// Starts a controller-side and a plant-side bridge on one stderr, ends both with a SIGTERM
/// once they run, and returns their stderr's records.
fn two_bridges_ended_together() -> Vec<String> {
    let (read, write) = record_pair();
    let prefix = common::unique_prefix("bridge_lines");
    let mut children: Vec<_> = ["controller", "plant"]
        .iter()
        .map(|role| {
            Command::new(common::funnelrt_bin())
                .args(["bridge", "--role", role, "--services"])
                .arg(format!("{prefix}-{role}"))
                .args(["--listen", "tcp/127.0.0.1:0", "--no-rt"])
                .args(["--max-seconds", "60"])
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::from(write.try_clone().unwrap()))
                .spawn()
                .expect("start a bridge")
        })
        .collect();
    drop(write);
    // Long enough for each bridge to have installed its signal handler and opened its session
    // (a bridge killed before that ends without its last line, which fails below).
    std::thread::sleep(Duration::from_secs(2));
    for child in &children {
        common::signal(child, libc::SIGTERM);
    }
    for child in &mut children {
        assert!(
            common::wait_bounded(child, Duration::from_secs(120)),
            "a bridge failed"
        );
    }
    records(&read)
}

#[test]
fn every_line_a_bridge_writes_is_one_write_that_names_its_bridge() {
    let records = two_bridges_ended_together();
    let all = records.concat();
    for record in &records {
        assert!(
            record.ends_with('\n') && !record[..record.len() - 1].contains('\n'),
            "a write that is not one whole line: {record:?} (all of stderr:\n{all})"
        );
        assert!(
            record.starts_with("funnelrt bridge (controller): ")
                || record.starts_with("funnelrt bridge (plant): "),
            "a line that does not name its bridge: {record:?} (all of stderr:\n{all})"
        );
    }
    let last_lines = records
        .iter()
        .filter(|l| l.contains("; clock round trip p50 ") && l.contains(", peer offset "))
        .count();
    assert_eq!(last_lines, 2, "{all}");
}
