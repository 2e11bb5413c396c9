//! The loop driver on a loop of its own: the absolute deadline grid, skipped deadlines counted
//! (every grid point either run or counted), catching up, a moved grid, every way to end, and
//! no heap allocation in the driver's path. The checks hold on a loaded machine: they assert
//! what the grid makes exact (deadlines on the grid, counts that add up) and lower bounds that
//! lateness can only raise, never a wall-clock bound.

use funnelrt_model::time::Nanos;
use funnelrt_runtime::driver::{Behind, End, Flow, Limits, Pace, Periodic, drive};
use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_wire::realtime::{self, WaitMode};

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

/// Deadlines a test loop records at most.
const KEPT: usize = 64;

/// A loop that records its deadlines and wake-ups in fixed arrays, sleeps `late_by` in cycle
/// `late_at`, moves its grid or stops as told.
struct Probe {
    deadlines: [Nanos; KEPT],
    wakes: [Nanos; KEPT],
    ran: usize,
    skipped: u64,
    late_at: u64,
    late_by: std::time::Duration,
    move_at: Option<(u64, Nanos)>,
    stop_at_cycle: Option<u64>,
    stop_before_cycles: Option<u64>,
}

impl Probe {
    fn new() -> Self {
        Self {
            deadlines: [Nanos(0); KEPT],
            wakes: [Nanos(0); KEPT],
            ran: 0,
            skipped: 0,
            late_at: u64::MAX,
            late_by: std::time::Duration::ZERO,
            move_at: None,
            stop_at_cycle: None,
            stop_before_cycles: None,
        }
    }

    fn deadlines(&self) -> &[Nanos] {
        &self.deadlines[..self.ran.min(KEPT)]
    }
}

impl Periodic for Probe {
    type Stop = u64;

    fn stop_before(&self, cycles: u64) -> Option<u64> {
        self.stop_before_cycles.filter(|&n| cycles >= n)
    }

    fn cycle(&mut self, k: u64, deadline: Nanos, wake: Nanos) -> Flow<u64> {
        if self.ran < KEPT {
            self.deadlines[self.ran] = deadline;
            self.wakes[self.ran] = wake;
        }
        self.ran += 1;
        if k == self.late_at {
            std::thread::sleep(self.late_by);
        }
        if self.stop_at_cycle == Some(k) {
            return Flow::Stop(k);
        }
        match self.move_at {
            Some((at, next)) if at == k => Flow::MoveTo(next),
            _ => Flow::Next,
        }
    }

    fn skipped(&mut self, n: u64) {
        self.skipped += n;
    }
}

const PERIOD: Nanos = Nanos(2_000_000);

fn pace(behind: Behind) -> Pace {
    Pace {
        period: PERIOD,
        wait: WaitMode::Sleep,
        spin: Nanos(0),
        behind,
    }
}

fn cycles(n: u64) -> Limits {
    Limits {
        cycles: Some(n),
        duration: None,
    }
}

/// The grid index of each deadline, asserting that it lies on the grid `first + j·T`.
fn grid_indices(first: Nanos, deadlines: &[Nanos]) -> Vec<i64> {
    deadlines
        .iter()
        .map(|d| {
            let offset = (*d - first).0;
            assert_eq!(
                offset % PERIOD.0,
                0,
                "deadline {d:?} off the grid of {first:?}"
            );
            offset / PERIOD.0
        })
        .collect()
}

#[test]
fn every_deadline_of_the_grid_is_either_run_or_counted_as_skipped() {
    let mut probe = Probe::new();
    // 7 ms late in cycle 3 at a 2 ms period: at least 3 deadlines passed over (more on a
    // loaded machine, never fewer).
    probe.late_at = 3;
    probe.late_by = std::time::Duration::from_millis(7);
    let first = realtime::now() + PERIOD;
    let ran = drive(&mut probe, first, &pace(Behind::Skip), &cycles(20));
    assert_eq!(ran.end, End::CycleLimit);
    assert_eq!(ran.cycles, 20);
    let j = grid_indices(first, probe.deadlines());
    assert_eq!(j[0], 0, "the first cycle runs at the first deadline");
    assert!(j.windows(2).all(|w| w[1] > w[0]), "deadlines ascend: {j:?}");
    assert_eq!(
        *j.last().unwrap() as u64 + 1,
        ran.cycles + probe.skipped,
        "grid points up to the last deadline = cycles run + deadlines skipped ({j:?})"
    );
    assert!(probe.skipped >= 3, "skipped {}", probe.skipped);
    assert!(
        j[4] - j[3] >= 4,
        "the cycle after the late one skipped: {j:?}"
    );
    let woke_in_time = probe.deadlines().iter().zip(&probe.wakes);
    assert!(woke_in_time.into_iter().all(|(d, w)| w >= d));
}

#[test]
fn catching_up_runs_every_deadline_of_the_grid_late_and_skips_none() {
    let mut probe = Probe::new();
    probe.late_at = 3;
    probe.late_by = std::time::Duration::from_millis(7);
    let first = realtime::now() + PERIOD;
    let ran = drive(&mut probe, first, &pace(Behind::CatchUp), &cycles(12));
    assert_eq!(
        (ran.end, ran.cycles, probe.skipped),
        (End::CycleLimit, 12, 0)
    );
    let j = grid_indices(first, probe.deadlines());
    assert_eq!(j, (0..12).collect::<Vec<_>>());
    // The deadline after the late cycle had passed when it ran: it ran late, not skipped.
    assert!(probe.wakes[4] - probe.deadlines[4] > Nanos(0));
}

#[test]
fn a_moved_grid_goes_on_from_the_deadline_the_loop_named() {
    let mut probe = Probe::new();
    let first = realtime::now() + PERIOD;
    let moved = first + Nanos(PERIOD.0 * 5 + PERIOD.0 / 2);
    probe.move_at = Some((2, moved));
    let ran = drive(&mut probe, first, &pace(Behind::CatchUp), &cycles(6));
    assert_eq!(ran.cycles, 6);
    let d = probe.deadlines();
    assert_eq!(&grid_indices(first, &d[..3]), &[0, 1, 2]);
    assert_eq!(&grid_indices(moved, &d[3..]), &[0, 1, 2]);
}

#[test]
fn the_loop_ends_at_its_own_stop_before_a_wait_or_after_a_cycle() {
    // Before a wait: no fourth cycle runs.
    let mut probe = Probe::new();
    probe.stop_before_cycles = Some(3);
    let ran = drive(
        &mut probe,
        realtime::now(),
        &pace(Behind::Skip),
        &cycles(50),
    );
    assert_eq!((ran.end, ran.cycles, probe.ran), (End::Stopped(3), 3, 3));

    // After a cycle: that cycle counts, the limit is never reached.
    let mut probe = Probe::new();
    probe.stop_at_cycle = Some(4);
    let ran = drive(
        &mut probe,
        realtime::now(),
        &pace(Behind::Skip),
        &cycles(50),
    );
    assert_eq!((ran.end, ran.cycles), (End::Stopped(4), 5));

    // A last late cycle that stops: the deadlines it passed over are still counted.
    let mut probe = Probe::new();
    probe.stop_at_cycle = Some(1);
    probe.late_at = 1;
    probe.late_by = std::time::Duration::from_millis(7);
    let ran = drive(
        &mut probe,
        realtime::now(),
        &pace(Behind::Skip),
        &cycles(50),
    );
    assert_eq!((ran.end, ran.cycles), (End::Stopped(1), 2));
    assert!(probe.skipped >= 3, "skipped {}", probe.skipped);
}

#[test]
fn the_time_limit_ends_the_loop_once_it_has_passed() {
    let mut probe = Probe::new();
    let limits = Limits {
        cycles: None,
        duration: Some(Nanos(20_000_000)),
    };
    let start = realtime::now();
    let ran = drive(&mut probe, start, &pace(Behind::Skip), &limits);
    let took = realtime::now() - start;
    assert_eq!(ran.end, End::TimeLimit);
    assert!(took > Nanos(20_000_000), "ended after {took:?}");
    assert!(ran.cycles >= 1);
}

#[test]
fn a_zero_period_runs_the_cycles_back_to_back_at_the_first_deadline() {
    let mut probe = Probe::new();
    let first = realtime::now();
    let back_to_back = Pace {
        period: Nanos(0),
        ..pace(Behind::CatchUp)
    };
    let ran = drive(&mut probe, first, &back_to_back, &cycles(10));
    assert_eq!(
        (ran.end, ran.cycles, probe.skipped),
        (End::CycleLimit, 10, 0)
    );
    assert!(probe.deadlines().iter().all(|&d| d == first));
}

#[test]
fn the_driver_allocates_nothing_per_cycle() {
    // A loop body that allocates nothing, 200 cycles at 0.2 ms with skips and the time-limit
    // check on: whatever the driver did per cycle would show up in the count.
    let mut probe = Probe::new();
    probe.late_at = 100;
    probe.late_by = std::time::Duration::from_millis(1);
    let fast = Pace {
        period: Nanos(200_000),
        ..pace(Behind::Skip)
    };
    let limits = Limits {
        cycles: Some(200),
        duration: Some(Nanos(60_000_000_000)),
    };
    let before = allocations();
    let ran = drive(&mut probe, realtime::now(), &fast, &limits);
    let allocated = allocations() - before;
    assert_eq!(ran.cycles, 200);
    assert!(
        probe.skipped >= 1,
        "the late cycle skipped {}",
        probe.skipped
    );
    assert_eq!(
        allocated, 0,
        "the driver allocated {allocated} times in 200 cycles"
    );
}
