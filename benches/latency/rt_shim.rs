//! Stand-in for `funnelrt_shared::realtime` (the `ipc` branch) until it is on main: the same
//! names and signatures, so that switching is one `use` line. Deleted when it lands.

/// How to wait for a deadline (as `realtime::WaitMode`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitMode {
    /// `clock_nanosleep(TIMER_ABSTIME)` to the deadline.
    Sleep,
    /// Busy-wait on the clock.
    Spin,
    /// Sleep to `HYBRID_SPIN` before the deadline, then spin.
    Hybrid,
}

/// How long hybrid waiting spins before a deadline (ns).
pub const HYBRID_SPIN_NS: i64 = 80_000;

fn sleep_until(deadline: i64) {
    let ts = libc::timespec {
        tv_sec: deadline.div_euclid(1_000_000_000),
        tv_nsec: deadline.rem_euclid(1_000_000_000),
    };
    // SAFETY: valid timespec, null remainder with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

/// Waits until `deadline` (CLOCK_MONOTONIC ns) and returns the wake-up time.
pub fn wait_until(deadline: i64, mode: WaitMode) -> i64 {
    let spin = |d: i64| {
        while crate::sys::now_ns() < d {
            std::hint::spin_loop();
        }
    };
    match mode {
        WaitMode::Sleep => sleep_until(deadline),
        WaitMode::Spin => spin(deadline),
        WaitMode::Hybrid => {
            sleep_until(deadline - HYBRID_SPIN_NS);
            spin(deadline);
        }
    }
    crate::sys::now_ns()
}
