//! The few OS calls the harness needs: the monotonic clock, pinning, the scheduling policy
//! actually obtained, and the child processes of the two-process rows.

use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use crate::stats::Policy;

/// CLOCK_MONOTONIC in ns (vDSO, no allocation, no syscall on this machine's clocksource).
#[inline]
pub fn now_ns() -> i64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: `ts` is a valid out-pointer; CLOCK_MONOTONIC always exists.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec * 1_000_000_000 + ts.tv_nsec
}

/// Pins the calling thread to `core` (an explicit core id, not an index into the current
/// affinity mask, which a pinned parent's children inherit); an error names the core when it
/// does not exist.
pub fn pin(core: usize) -> Result<(), String> {
    // SAFETY: a plain query.
    let online = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) };
    if core as i64 >= online as i64 {
        return Err(format!("core {core} does not exist: {online} cores online"));
    }
    if core_affinity::set_for_current(core_affinity::CoreId { id: core }) {
        Ok(())
    } else {
        Err(format!("sched_setaffinity to core {core} failed"))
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

/// Asks for SCHED_FIFO at `prio` for the calling thread; returns whether it was granted.
pub fn set_fifo(prio: i32) -> bool {
    let p = libc::sched_param {
        sched_priority: prio,
    };
    // SAFETY: valid param for the calling thread.
    unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &p) == 0 }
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
        // The measuring process is pinned; its children must not inherit that mask, or they
        // could not pin themselves to another core.
        // SAFETY: sched_setaffinity is async-signal-safe; the set lives on the child's stack.
        unsafe {
            use std::os::unix::process::CommandExt;
            cmd.pre_exec(|| {
                let mut set: libc::cpu_set_t = std::mem::zeroed();
                for c in 0..libc::CPU_SETSIZE as usize {
                    libc::CPU_SET(c, &mut set);
                }
                libc::sched_setaffinity(0, std::mem::size_of::<libc::cpu_set_t>(), &set);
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
