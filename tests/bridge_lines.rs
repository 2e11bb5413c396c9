//! Bridges that end together on one stderr pipe (as the two bridges of `funnelrt run
//! --two-hosts` share the launcher's) leave whole lines, each naming its bridge: the last line
//! of each is written in one piece (issue 28: the two bridges' last lines came out
//! interleaved). Several bridges end on one SIGTERM each at the same moment, so their last
//! lines race.

mod common;

use std::io::Read as _;
use std::os::fd::{FromRawFd as _, OwnedFd};
use std::process::{Command, Stdio};
use std::time::Duration;

/// A pipe: (read end, write end).
fn pipe() -> (std::fs::File, OwnedFd) {
    let mut fds = [0; 2];
    // SAFETY: plain syscall writing two descriptors into `fds`.
    assert_eq!(unsafe { libc::pipe(fds.as_mut_ptr()) }, 0, "pipe(2)");
    // SAFETY: both descriptors were just created and are owned here alone.
    unsafe {
        (
            std::fs::File::from_raw_fd(fds[0]),
            OwnedFd::from_raw_fd(fds[1]),
        )
    }
}

/// Starts `count` bridges on one stderr pipe, ends them all with one SIGTERM each once they run,
/// and returns what they wrote.
fn bridges_ended_together(count: usize, round: usize) -> String {
    let (mut read, write) = pipe();
    let prefix = common::unique_prefix("bridge_lines");
    let mut children: Vec<_> = (0..count)
        .map(|i| {
            let role = if i % 2 == 0 { "controller" } else { "plant" };
            Command::new(common::funnelrt_bin())
                .args(["bridge", "--role", role, "--services"])
                .arg(format!("{prefix}-{round}-{i}"))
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
    // Long enough for every bridge to have installed its signal handler and opened its
    // session (a bridge killed before that ends without its last line, which fails below).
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
    let mut text = String::new();
    read.read_to_string(&mut text).unwrap();
    text
}

#[test]
fn bridges_ending_together_on_one_pipe_leave_whole_lines_that_name_their_bridge() {
    // Before the fix, one round of eight bridges ended on SIGTERM together interleaved two of
    // their last lines in about one round of four.
    const BRIDGES: usize = 8;
    for round in 0..3 {
        let text = bridges_ended_together(BRIDGES, round);
        for line in text.lines() {
            assert!(
                line.starts_with("funnelrt bridge (controller): ")
                    || line.starts_with("funnelrt bridge (plant): "),
                "a line that is not one bridge's whole line: `{line}` in\n{text}"
            );
        }
        let last_lines = text
            .lines()
            .filter(|l| l.contains("; clock round trip p50 ") && l.contains(", peer offset "))
            .count();
        assert_eq!(last_lines, BRIDGES, "{text}");
    }
}
