//! Keeping the run's cores awake: one SCHED_IDLE thread per core of the run that loops on a
//! flag while the run lasts, so the virtual CPUs never go idle.
//!
//! Why: on a VM an idle vCPU is handed back to the hypervisor, and the wake-up at the next
//! deadline is then late by the host's scheduling (0.1–6 ms seen here; docs/benchmarks.md,
//! "Idle states"). The PM QoS request of both processes keeps the guest's idle loop in its
//! polling state, but that loop spins on PAUSE, which a hypervisor may read as lock spinning
//! and deschedule. A SCHED_IDLE thread takes only time no other thread wants (the kernel
//! preempts it at every wake-up of any other thread), so the run's processes, the tests beside
//! it and the shell lose nothing; what it costs is host CPU time (each core shows busy for the
//! run's duration). `funnelrt run --no-keep-awake` turns it off.
//!
//! The loop is bounded: it ends when the run ends ([`KeepAwake`] is dropped) or at the run's
//! time bound, whichever comes first.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::thread::JoinHandle;

use funnelrt_shared::realtime;
use funnelrt_shared::time::Nanos;

/// The threads keeping the run's cores awake; dropping it stops and joins them.
pub struct KeepAwake {
    stop: Arc<AtomicBool>,
    threads: Vec<JoinHandle<()>>,
}

impl KeepAwake {
    /// Starts one SCHED_IDLE thread on each of `cores` (duplicates once), each looping until
    /// the value is dropped or `until` passes. Returns the warnings of what could not be done
    /// (a core that does not exist, a refused policy): the run goes on without that thread.
    pub fn start(cores: &[usize], until: Nanos) -> (Self, Vec<String>) {
        let stop = Arc::new(AtomicBool::new(false));
        let mut unique = cores.to_vec();
        unique.sort_unstable();
        unique.dedup();
        let mut warnings = Vec::new();
        let mut threads = Vec::new();
        for core in unique {
            let (ready_tx, ready_rx) = std::sync::mpsc::channel();
            let flag = Arc::clone(&stop);
            let spawned = std::thread::Builder::new()
                .name(format!("keep-awake-{core}"))
                .spawn(move || {
                    let setup = idle_on(core);
                    let ok = setup.is_ok();
                    let _ = ready_tx.send(setup);
                    if ok {
                        keep_busy(&flag, until);
                    }
                });
            match spawned {
                Ok(handle) => {
                    if let Ok(Err(e)) = ready_rx.recv() {
                        warnings.push(format!("core {core} not kept awake: {e}"));
                    }
                    threads.push(handle);
                }
                Err(e) => warnings.push(format!("core {core} not kept awake: {e}")),
            }
        }
        (Self { stop, threads }, warnings)
    }
}

impl Drop for KeepAwake {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        for t in self.threads.drain(..) {
            let _ = t.join();
        }
    }
}

/// Pins the calling thread to `core` and gives it the SCHED_IDLE policy.
fn idle_on(core: usize) -> Result<(), String> {
    realtime::pin_to_core(core)?;
    let param = libc::sched_param { sched_priority: 0 };
    // SAFETY: pid 0 is the calling thread; param is valid.
    if unsafe { libc::sched_setscheduler(0, libc::SCHED_IDLE, &param) } != 0 {
        return Err(format!(
            "SCHED_IDLE refused ({})",
            std::io::Error::last_os_error()
        ));
    }
    Ok(())
}

/// Loops until `stop` is set or `until` passes. No PAUSE instruction (`spin_loop`): the point
/// is a vCPU the hypervisor sees working, not one it may take for a spinning lock waiter.
fn keep_busy(stop: &AtomicBool, until: Nanos) {
    while !stop.load(Ordering::Relaxed) && realtime::now() < until {}
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_threads_are_idle_class_on_their_cores_and_end_when_dropped_or_at_the_bound() {
        let start = realtime::now();
        let (awake, warnings) = KeepAwake::start(&[0, 0], start + Nanos::from_secs_f64(30.0));
        assert!(warnings.is_empty(), "{warnings:?}");
        assert_eq!(awake.threads.len(), 1, "a repeated core gets one thread");
        drop(awake);
        assert!(
            realtime::now() - start < Nanos::from_secs_f64(5.0),
            "dropping stops the loop long before its bound"
        );

        // The bound alone ends it, without the flag.
        let stop = AtomicBool::new(false);
        let until = realtime::now() + Nanos::from_secs_f64(0.05);
        keep_busy(&stop, until);
        assert!(realtime::now() >= until);

        let (_, warnings) = KeepAwake::start(&[9999], realtime::now());
        assert_eq!(warnings.len(), 1);
        assert!(warnings[0].contains("core 9999"), "{warnings:?}");
    }

    #[test]
    fn the_policy_is_sched_idle() {
        let handle = std::thread::spawn(|| {
            idle_on(0).unwrap();
            // SAFETY: plain syscall on the calling thread.
            unsafe { libc::sched_getscheduler(0) }
        });
        assert_eq!(handle.join().unwrap(), libc::SCHED_IDLE);
    }
}
