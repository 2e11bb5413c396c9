//! Real-time helpers of the plant and controller processes: the monotonic clock, waiting for an
//! absolute deadline, pinning to a core, SCHED_FIFO and mlockall, and SIGINT/SIGTERM handling.
//!
//! Deadlines are absolute (`next = previous + period`, RTIC's `delay_until`): a late wake-up
//! shortens the next wait instead of shifting every later deadline, so the loop never drifts.
//! `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` sleeps to the deadline itself; iceoryx2's
//! `Node::wait` is a relative sleep and would drift.

use std::sync::atomic::{AtomicBool, Ordering};

use funnelrt_model::time::Nanos;

/// Why a real-time preparation could not be made, with the offending value; the messages are
/// the lines the processes print as warnings or errors.
#[derive(Debug, thiserror::Error)]
pub enum RealtimeError {
    /// `--wait` named no wait mode.
    #[error("unknown wait mode `{0}` (allowed: sleep, spin, hybrid)")]
    UnknownWaitMode(String),
    /// The OS did not list the cores.
    #[error("cannot list the cores of this machine")]
    NoCoreList,
    /// The requested core is not one of the machine's.
    #[error("core {core} does not exist (cores: {})", list(cores))]
    NoSuchCore {
        /// The core asked for.
        core: usize,
        /// The cores the OS lists.
        cores: Vec<usize>,
    },
    /// The OS refused to set the thread's affinity.
    #[error("the OS refused to pin this thread to core {core}")]
    PinRefused {
        /// The core asked for.
        core: usize,
    },
    /// The PM QoS file could not be opened or written.
    #[error("{path}: {error}")]
    WakeupLatency {
        /// The file (`/dev/cpu_dma_latency`).
        path: &'static str,
        /// What the OS said.
        error: std::io::Error,
    },
    /// A signal handler could not be installed.
    #[error("cannot install the handler for signal {signal}: {error}")]
    SignalHandler {
        /// The signal number.
        signal: libc::c_int,
        /// What the OS said.
        error: std::io::Error,
    },
}

/// `0, 1, 2`: the cores of [`RealtimeError::NoSuchCore`]'s message.
fn list(cores: &[usize]) -> String {
    cores
        .iter()
        .map(|c| c.to_string())
        .collect::<Vec<_>>()
        .join(", ")
}

/// `CLOCK_MONOTONIC` now, the clock of every deadline and stamp of a run.
///
/// # Allocation
/// None.
pub fn now() -> Nanos {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: a valid timespec on the stack; CLOCK_MONOTONIC always exists on Linux.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    Nanos(ts.tv_sec * 1_000_000_000 + ts.tv_nsec)
}

/// How to wait for a deadline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WaitMode {
    /// `clock_nanosleep` to the deadline: no CPU used, wake-up lateness is the kernel's
    /// (tens of µs on a non-RT kernel).
    Sleep,
    /// Busy-wait on the clock: the lowest lateness, one core fully used. Never combined with
    /// SCHED_FIFO ([`elevate`] refuses).
    Spin,
    /// Sleep to [`hybrid_spin`] before the deadline, then spin the rest.
    Hybrid,
}

/// The longest [`WaitMode::Hybrid`] spins before a deadline: 80 µs covers the p99 wake-up
/// lateness of `clock_nanosleep` under SCHED_FIFO on this VM (tens of µs, docs/benchmarks.md),
/// so the spin absorbs the kernel's lateness at 1 kHz for 8 % of a core.
pub const HYBRID_SPIN_MAX: Nanos = Nanos(80_000);

/// The share of a period [`WaitMode::Hybrid`] may spin before one deadline, as a divisor of
/// the period: at most T/10. The plant waits twice per period, so its spin is at most 20 % of a
/// core and the controller's 10 %, at every rate; a fixed 80 µs would spin 80 % of a 10 kHz
/// period (160 % for the plant, i.e. always) and leave the other workers of a shared core, and
/// the other process's wake-ups, too little.
pub const HYBRID_SPIN_PERIOD_DIVISOR: i64 = 10;

/// The largest share of a period a tuned hybrid spin (`--spin-us`) may take before one
/// deadline: 40 %. The plant waits twice per period, so it spins at most 80 % of its core and
/// leaves at least a fifth of every period to the rest of the machine: with SCHED_FIFO and no
/// RT throttling, a spin that never ended on both cores at once would starve it.
pub const HYBRID_SPIN_MAX_SHARE: f64 = 0.4;

/// How long [`WaitMode::Hybrid`] spins before each deadline of a loop with `period` by default:
/// min([`HYBRID_SPIN_MAX`], T / [`HYBRID_SPIN_PERIOD_DIVISOR`]), never negative. A process
/// started with `--spin-us` spins that long instead (at most [`HYBRID_SPIN_MAX_SHARE`] of T).
pub fn hybrid_spin(period: Nanos) -> Nanos {
    Nanos(
        HYBRID_SPIN_MAX
            .0
            .min(period.0 / HYBRID_SPIN_PERIOD_DIVISOR)
            .max(0),
    )
}

impl std::str::FromStr for WaitMode {
    type Err = RealtimeError;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "sleep" => Ok(Self::Sleep),
            "spin" => Ok(Self::Spin),
            "hybrid" => Ok(Self::Hybrid),
            other => Err(RealtimeError::UnknownWaitMode(other.to_owned())),
        }
    }
}

impl std::fmt::Display for WaitMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Sleep => "sleep",
            Self::Spin => "spin",
            Self::Hybrid => "hybrid",
        })
    }
}

/// Sleeps with `clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME)` until `deadline`. Returns early
/// when a signal interrupts the sleep (the caller checks [`termination_requested`]).
fn sleep_until(deadline: Nanos) {
    let ts = libc::timespec {
        tv_sec: deadline.0.div_euclid(1_000_000_000),
        tv_nsec: deadline.0.rem_euclid(1_000_000_000),
    };
    // SAFETY: a valid timespec; the remaining-time pointer may be null with TIMER_ABSTIME.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &ts,
            std::ptr::null_mut(),
        )
    };
}

/// Spins until `deadline` (bounded by it: a past deadline returns at once) or termination.
fn spin_until(deadline: Nanos) {
    while now() < deadline && !termination_requested() {
        std::hint::spin_loop();
    }
}

/// Waits until the absolute time `deadline` on [`now`]'s clock and returns the wake-up time.
/// `spin` is how long [`WaitMode::Hybrid`] spins before the deadline (the loop's
/// [`hybrid_spin`] of its period, or a tuned value; ignored by the other modes). A deadline in
/// the past returns at once. A termination signal ends the wait early.
///
/// # Allocation
/// None.
pub fn wait_until(deadline: Nanos, mode: WaitMode, spin: Nanos) -> Nanos {
    match mode {
        WaitMode::Sleep => sleep_until(deadline),
        WaitMode::Spin => spin_until(deadline),
        WaitMode::Hybrid => {
            sleep_until(deadline - spin);
            spin_until(deadline);
        }
    }
    now()
}

/// Pins the calling thread to the core with the given id (as listed by the OS, 0-based).
pub fn pin_to_core(core: usize) -> Result<(), RealtimeError> {
    let ids = core_affinity::get_core_ids().ok_or(RealtimeError::NoCoreList)?;
    let id =
        ids.iter()
            .find(|c| c.id == core)
            .copied()
            .ok_or_else(|| RealtimeError::NoSuchCore {
                core,
                cores: ids.iter().map(|c| c.id).collect(),
            })?;
    if core_affinity::set_for_current(id) {
        Ok(())
    } else {
        Err(RealtimeError::PinRefused { core })
    }
}

/// What [`elevate`] achieved; warnings for what it could not do.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Elevation {
    /// SCHED_FIFO at the requested priority is active.
    pub fifo: bool,
    /// All current and future pages are locked in RAM.
    pub memory_locked: bool,
    /// One line per thing that was not done, and why.
    pub warnings: Vec<String>,
}

/// Asks for SCHED_FIFO at `priority` (1..=99) and `mlockall(MCL_CURRENT | MCL_FUTURE)`, when the
/// process is permitted (root or CAP_SYS_NICE / CAP_IPC_LOCK and rlimits). Refuses SCHED_FIFO with
/// [`WaitMode::Spin`]: a spinning FIFO thread starves its core. Never fails: what it cannot do
/// is reported in [`Elevation::warnings`], and the process runs on as SCHED_OTHER.
pub fn elevate(priority: i32, mode: WaitMode) -> Elevation {
    let mut out = Elevation::default();
    if mode == WaitMode::Spin {
        out.warnings.push(
            "SCHED_FIFO not requested: --wait spin would starve the core; running SCHED_OTHER"
                .into(),
        );
    } else {
        let param = libc::sched_param {
            sched_priority: priority.clamp(1, 99),
        };
        // SAFETY: pid 0 is the calling thread; param is valid.
        if unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) } == 0 {
            out.fifo = true;
            // The default 50 µs timer slack would delay every absolute-deadline wake-up.
            // SAFETY: plain prctl on the calling thread.
            unsafe { libc::prctl(libc::PR_SET_TIMERSLACK, 1 as libc::c_ulong) };
        } else {
            out.warnings.push(format!(
                "SCHED_FIFO refused ({}); running SCHED_OTHER: expect more wake-up jitter \
                 (run as root or grant CAP_SYS_NICE)",
                std::io::Error::last_os_error()
            ));
        }
    }
    // SAFETY: plain syscall.
    if unsafe { libc::mlockall(libc::MCL_CURRENT | libc::MCL_FUTURE) } == 0 {
        out.memory_locked = true;
    } else {
        out.warnings.push(format!(
            "mlockall refused ({}); pages may be swapped or faulted in during the loop \
             (raise RLIMIT_MEMLOCK or grant CAP_IPC_LOCK)",
            std::io::Error::last_os_error()
        ));
    }
    out
}

/// Pins to `core` (if given) and asks for SCHED_FIFO at `fifo_priority` with mlockall and a
/// zero wake-up latency of idle CPUs (if given): the real-time setup both processes do before
/// their loop. Returns one warning line per thing that could not be done; the process runs on
/// without it.
pub fn prepare(core: Option<usize>, fifo_priority: Option<i32>, mode: WaitMode) -> Vec<String> {
    let mut warnings = Vec::new();
    if let Some(Err(e)) = core.map(pin_to_core) {
        warnings.push(format!("not pinned: {e}"));
    }
    if let Some(priority) = fifo_priority {
        warnings.extend(elevate(priority, mode).warnings);
        if let Err(e) = request_zero_wakeup_latency() {
            warnings.push(format!(
                "idle CPUs may sleep deeply ({e}): wake-ups can be late by hundreds of µs, in a \
                 VM above all"
            ));
        }
    }
    warnings
}

/// The open PM QoS request of this process (released when the process exits).
static WAKEUP_LATENCY_REQUEST: std::sync::OnceLock<std::fs::File> = std::sync::OnceLock::new();

/// Asks the kernel's PM QoS for a CPU wake-up latency of 0 µs for as long as this process
/// lives (`/dev/cpu_dma_latency`, as cyclictest does): idle CPUs then stay in their polling
/// idle state instead of halting. In a VM a halted vCPU is descheduled by the hypervisor and
/// its wake-up at the next deadline is late by 0.1–6 ms (docs/benchmarks.md, "Idle states");
/// the price is that idle CPUs poll (host CPU time, no guest task is delayed).
pub fn request_zero_wakeup_latency() -> Result<(), RealtimeError> {
    if WAKEUP_LATENCY_REQUEST.get().is_some() {
        return Ok(());
    }
    let path = "/dev/cpu_dma_latency";
    let mut file = std::fs::OpenOptions::new()
        .write(true)
        .open(path)
        .map_err(|error| RealtimeError::WakeupLatency { path, error })?;
    std::io::Write::write_all(&mut file, &0i32.to_ne_bytes())
        .map_err(|error| RealtimeError::WakeupLatency { path, error })?;
    let _ = WAKEUP_LATENCY_REQUEST.set(file);
    Ok(())
}

static TERMINATION: AtomicBool = AtomicBool::new(false);

extern "C" fn on_termination(_signal: libc::c_int) {
    TERMINATION.store(true, Ordering::SeqCst);
}

/// Installs handlers for SIGINT and SIGTERM that only set a flag ([`termination_requested`]), so
/// the loops end at their next check and flush their recordings. Async-signal-safe.
pub fn install_termination_handler() -> Result<(), RealtimeError> {
    for signal in [libc::SIGINT, libc::SIGTERM] {
        // SAFETY: a zeroed sigaction with a valid handler and an empty mask; no SA_RESTART, so
        // a sleeping clock_nanosleep returns EINTR and the loop sees the flag.
        let ok = unsafe {
            let mut action: libc::sigaction = std::mem::zeroed();
            action.sa_sigaction = on_termination as extern "C" fn(libc::c_int) as usize;
            libc::sigemptyset(&mut action.sa_mask);
            libc::sigaction(signal, &action, std::ptr::null_mut()) == 0
        };
        if !ok {
            return Err(RealtimeError::SignalHandler {
                signal,
                error: std::io::Error::last_os_error(),
            });
        }
    }
    Ok(())
}

/// True once SIGINT or SIGTERM arrived (after [`install_termination_handler`]).
///
/// # Allocation
/// None.
pub fn termination_requested() -> bool {
    TERMINATION.load(Ordering::Relaxed)
}

/// A session id for a process run: distinct between runs and restarts (time, pid and the
/// address-space layout mixed by SplitMix64), never 0.
pub fn session_id() -> u64 {
    let local = 0u8;
    let mut z =
        (now().0 as u64) ^ (u64::from(std::process::id()) << 32) ^ (&local as *const u8 as u64);
    z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    (z ^ (z >> 31)).max(1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hybrid_spin_is_80_us_at_1_khz_and_a_tenth_of_the_period_above() {
        assert_eq!(hybrid_spin(Nanos(1_000_000)), Nanos(80_000));
        assert_eq!(hybrid_spin(Nanos(800_000)), Nanos(80_000));
        assert_eq!(hybrid_spin(Nanos(100_000)), Nanos(10_000));
        assert_eq!(hybrid_spin(Nanos(10_000)), Nanos(1_000));
        assert_eq!(hybrid_spin(Nanos(0)), Nanos(0));
    }

    #[test]
    fn a_hybrid_wait_never_wakes_before_its_deadline() {
        for period in [Nanos(1_000_000), Nanos(100_000)] {
            let mut deadline = now() + period;
            for _ in 0..20 {
                let wake = wait_until(deadline, WaitMode::Hybrid, period);
                assert!(wake >= deadline, "woke {} ns early", (deadline - wake).0);
                deadline = deadline + period;
            }
        }
    }
}
