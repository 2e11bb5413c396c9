//! The few OS calls the harness needs: the monotonic clock, pinning, the scheduling policy
//! actually obtained, and the child processes of the two-process rows.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use funnelrt_shared::realtime;

use crate::stats::Policy;

/// CLOCK_MONOTONIC in ns: funnelrt's clock ([`realtime::now`]) as a plain integer.
#[inline]
pub fn now_ns() -> i64 {
    realtime::now().0
}

/// Pins the calling thread to `core` with funnelrt's [`realtime::pin_to_core`], after widening
/// its affinity to every core: a thread or child of a pinned process inherits the narrow mask,
/// in which the other core would not be listed.
pub fn pin(core: usize) -> Result<(), String> {
    unpin();
    realtime::pin_to_core(core).map_err(|e| e.to_string())
}

/// Lets the calling thread run on every core again.
pub fn unpin() {
    // SAFETY: a zeroed cpu_set_t filled by CPU_SET; async-signal-safe (used after fork too).
    unsafe {
        let mut set: libc::cpu_set_t = std::mem::zeroed();
        for c in 0..libc::CPU_SETSIZE as usize {
            libc::CPU_SET(c, &mut set);
        }
        libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
    }
}

/// The policy of the calling thread as the kernel reports it, e.g. `SCHED_FIFO/80`.
pub fn policy() -> Policy {
    // SAFETY: plain queries of the calling thread.
    let (pol, prio) = unsafe {
        let mut p = libc::sched_param { sched_priority: 0 };
        libc::sched_getparam(0, &mut p);
        (libc::sched_getscheduler(0), p.sched_priority)
    };
    Policy(match pol {
        libc::SCHED_FIFO => format!("SCHED_FIFO/{prio}"),
        libc::SCHED_RR => format!("SCHED_RR/{prio}"),
        libc::SCHED_OTHER => "SCHED_OTHER".into(),
        other => format!("policy {other}"),
    })
}

/// The time the hypervisor gave `core`'s virtual CPU to someone else so far (the `steal`
/// column of `/proc/stat`), in ms at the kernel's tick resolution (10 ms at USER_HZ 100);
/// `None` where it is not reported. Stolen time is a stall no scheduling setting can prevent.
pub fn steal_ms(core: usize) -> Option<u64> {
    let stat = std::fs::read_to_string("/proc/stat").ok()?;
    let key = format!("cpu{core}");
    let line = stat
        .lines()
        .find(|l| l.split_whitespace().next() == Some(key.as_str()))?;
    // Fields after the name: user nice system idle iowait irq softirq steal ...
    let ticks: u64 = line.split_whitespace().nth(8)?.parse().ok()?;
    // SAFETY: a plain query.
    let hz = unsafe { libc::sysconf(libc::_SC_CLK_TCK) };
    (hz > 0).then(|| ticks * 1000 / hz as u64)
}

/// Returns the calling thread to SCHED_OTHER.
pub fn set_other() {
    let p = libc::sched_param { sched_priority: 0 };
    // SAFETY: valid param for the calling thread.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_OTHER, &p) };
}

/// A child process of this bench binary in a given role, killed when dropped so that no
/// spinner outlives the row that started it.
pub struct Peer {
    child: Child,
}

impl Peer {
    /// Starts `current_exe --role ROLE ARGS..`; the child's output goes to this stderr.
    pub fn spawn(role: &str, args: &[String]) -> Result<Self, String> {
        let exe = std::env::current_exe().map_err(|e| format!("current_exe: {e}"))?;
        let mut cmd = Command::new(exe);
        // The measuring process is pinned; its children must not inherit that mask.
        // SAFETY: `unpin` only calls sched_setaffinity, which is async-signal-safe.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(|| {
                unpin();
                Ok(())
            });
        }
        let child = cmd
            .arg("--role")
            .arg(role)
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .map_err(|e| format!("cannot start the {role} peer: {e}"))?;
        Ok(Self { child })
    }

    /// Waits at most `limit` for the child to exit by itself, then kills it.
    pub fn finish(mut self, limit: Duration) -> Result<(), String> {
        let t = Instant::now();
        while t.elapsed() < limit {
            match self.child.try_wait() {
                Ok(Some(st)) if st.success() => return Ok(()),
                Ok(Some(st)) => return Err(format!("peer exited with {st}")),
                Ok(None) => std::thread::sleep(Duration::from_millis(5)),
                Err(e) => return Err(format!("waiting for the peer: {e}")),
            }
        }
        Err("peer did not exit in time; killed".into())
    }
}

impl Peer {
    /// Asks the child to stop (SIGTERM), then [`Self::finish`]es it.
    pub fn terminate(self, limit: Duration) -> Result<(), String> {
        // SAFETY: signalling our own child by pid.
        unsafe { libc::kill(self.child.id() as libc::pid_t, libc::SIGTERM) };
        self.finish(limit)
    }
}

impl Drop for Peer {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

/// A unique name for this run's shared objects (shm files, sockets, services).
pub fn run_tag() -> String {
    format!("funnelrt-bench-{}", std::process::id())
}
