//! `wake_*` rows: an absolute-deadline loop (next = previous + period) on one core, waiting with
//! funnelrt's own [`realtime::wait_until`] in sleep, spin or hybrid mode and raised with its
//! [`realtime::elevate`], measuring wake-up lateness (wake − deadline) and period
//! jitter (|wake_k − wake_{k−1} − T|), and counting deadline misses: a cycle that woke a full
//! period late or more. After a miss the loop skips the periods already past (so it cannot fall
//! behind permanently) and counts them; the lateness of the last tenth of the run shows whether
//! it is back on its grid (`on_grid_at_end`: median lateness there below one period).

use hdrhistogram::Histogram;

use crate::stats::{self, Policy, Row};
use crate::sys;
use funnelrt_shared::realtime::{self, WaitMode};
use funnelrt_shared::time::Nanos;

/// One loop-timing run's parameters.
#[derive(Clone, Copy)]
pub struct LoopSpec {
    /// Wait mode under test.
    pub mode: WaitMode,
    /// Period (ns).
    pub period_ns: i64,
    /// Run time (ns).
    pub duration_ns: i64,
    /// Core the loop thread is pinned to.
    pub core: usize,
    /// SCHED_FIFO priority to ask for in sleep and hybrid mode (spin runs SCHED_OTHER).
    pub fifo_prio: i32,
    /// Ask for SCHED_FIFO in spin mode too (the one `wake_spin_fifo_*` row).
    pub fifo_spin: bool,
}

/// What one run measured.
struct LoopResult {
    lateness: Histogram<u64>,
    jitter: Histogram<u64>,
    tail: Histogram<u64>,
    misses: u64,
    skipped: u64,
    policy: Policy,
    memory_locked: bool,
}

/// Short name of a mode in row names.
pub fn mode_name(mode: WaitMode) -> &'static str {
    match mode {
        WaitMode::Sleep => "sleep",
        WaitMode::Spin => "spin",
        WaitMode::Hybrid => "hybrid",
    }
}

/// Runs the loop on its own pinned thread and returns its `name` row.
pub fn run(name: &str, spec: LoopSpec) -> Result<Row, String> {
    let r = std::thread::scope(|s| s.spawn(move || measure(spec)).join())
        .map_err(|_| "loop thread panicked".to_string())??;
    let cycles = r.lateness.len();
    Ok(Row::new(name, r.lateness, r.policy)
        .with("period_ns", spec.period_ns)
        .with("jitter_p50_ns", r.jitter.value_at_quantile(0.5))
        .with("jitter_p99_ns", r.jitter.value_at_quantile(0.99))
        .with("jitter_max_ns", r.jitter.max())
        .with("deadline_misses", r.misses)
        .with("skipped_periods", r.skipped)
        .with("tail_p50_ns", r.tail.value_at_quantile(0.5))
        .with("tail_p99_ns", r.tail.value_at_quantile(0.99))
        .with(
            "on_grid_at_end",
            r.tail.value_at_quantile(0.5) < spec.period_ns as u64,
        )
        .with("duration_s", spec.duration_ns as f64 * 1e-9)
        .with("cycles", cycles)
        .with("mlockall", r.memory_locked))
}

fn measure(spec: LoopSpec) -> Result<LoopResult, String> {
    sys::pin(spec.core)?;
    // SCHED_FIFO for sleep and hybrid; `elevate` refuses it for spin (SCHED_OTHER then). The
    // `wake_spin_fifo_*` row measures what that refusal avoids, so it asks as hybrid does.
    let ask = if spec.fifo_spin {
        WaitMode::Hybrid
    } else {
        spec.mode
    };
    let elevation = realtime::elevate(spec.fifo_prio, ask);
    let policy = sys::policy();
    let mut lateness = stats::histogram();
    let mut jitter = stats::histogram();
    let mut tail = stats::histogram();
    let (mut misses, mut skipped) = (0u64, 0u64);
    let start = sys::now_ns() + spec.period_ns;
    let end = start + spec.duration_ns;
    let tail_from = end - spec.duration_ns / 10;
    let mut deadline = start;
    let spin = realtime::hybrid_spin(Nanos(spec.period_ns));
    let mut prev_wake: Option<i64> = None;
    while deadline < end {
        let wake = realtime::wait_until(Nanos(deadline), spec.mode, spin).0;
        let late = wake - deadline;
        stats::record(&mut lateness, late);
        if deadline >= tail_from {
            stats::record(&mut tail, late);
        }
        if let Some(p) = prev_wake {
            stats::record(&mut jitter, (wake - p - spec.period_ns).abs());
        }
        prev_wake = Some(wake);
        deadline += spec.period_ns;
        if late >= spec.period_ns {
            misses += 1;
        }
        // Periods already past are skipped, not caught up: the loop resumes on its grid.
        let now = sys::now_ns();
        while deadline <= now {
            deadline += spec.period_ns;
            skipped += 1;
            prev_wake = None;
        }
    }
    sys::set_other();
    Ok(LoopResult {
        lateness,
        jitter,
        tail,
        misses,
        skipped,
        policy,
        memory_locked: elevation.memory_locked,
    })
}
