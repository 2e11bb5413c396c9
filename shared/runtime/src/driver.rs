//! The one loop driver of the real-time processes: the controller's cycles, the plant's
//! periods (on its grid or in lock-step), the plant's wait for its first input and the
//! bridge's ping loop all run through [`drive`].
//!
//! The driver owns what every loop had written out for itself:
//!
//! - **the absolute deadline grid**: deadline j = first + j·T (`CONTRIBUTING.md` §8), never
//!   "sleep for a period", so lateness never accumulates into drift; a loop may move its grid
//!   ([`Flow::MoveTo`], the plant re-aligning to a restarted controller);
//! - **what happens when a cycle ends late** ([`Behind`]): skip to the next deadline of the same
//!   grid and count the skipped ones ([`Periodic::skipped`]), or run every deadline late until
//!   the loop has caught up;
//! - **termination**: the termination flag of the signal handler (SIGINT, SIGTERM), the cycle
//!   limit, the time limit and the loop's own reasons ([`Periodic::stop_before`] before a wait,
//!   [`Flow::Stop`] from a cycle), each reported as an [`End`].
//!
//! The loop itself ([`Periodic`]) keeps what is its own: the cycle body, its counters and its
//! log. After [`drive`] returns, the process turns the counters into its report and writes the
//! log and the report ([`crate::recording`]).

use funnelrt_model::time::Nanos;
use funnelrt_wire::realtime::{self, WaitMode};

/// A loop that [`drive`] runs: one cycle per deadline of its grid.
pub trait Periodic {
    /// Why the loop ended on its own (the horizon reached, a peer never heard, a failure).
    type Stop;

    /// Checked before each wait, after the termination flag and the limits: `Some` ends the
    /// loop before the next cycle. `cycles` is the number of cycles run so far. The default
    /// never stops.
    ///
    /// # Allocation
    /// None (the implementations must keep it so: it runs every cycle).
    fn stop_before(&self, cycles: u64) -> Option<Self::Stop> {
        let _ = cycles;
        None
    }

    /// Cycle `k` (counted from 0) at `deadline`, woken at `wake` (at or after the deadline).
    ///
    /// # Allocation
    /// None (the implementations must keep it so, but on the way out: a [`Flow::Stop`] may
    /// carry a formatted reason).
    fn cycle(&mut self, k: u64, deadline: Nanos, wake: Nanos) -> Flow<Self::Stop>;

    /// `n` deadlines were skipped after a late cycle (with [`Behind::Skip`] only). The default
    /// ignores them.
    fn skipped(&mut self, n: u64) {
        let _ = n;
    }
}

/// What a cycle tells the driver.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Flow<S> {
    /// Go on at the next deadline of the grid.
    Next,
    /// Go on with the grid moved: the next deadline is this one, the following ones a whole
    /// number of periods after it.
    MoveTo(Nanos),
    /// End the loop after this cycle.
    Stop(S),
}

/// What the driver does when a cycle ends after the next deadline.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Behind {
    /// More than a period behind: go on at the next deadline of the same grid that is still
    /// ahead (no drift, no burst of back-to-back cycles on old data) and count the deadlines
    /// passed over ([`Periodic::skipped`]).
    Skip,
    /// Run every deadline, late ones back to back, until the loop has caught up (a plant whose
    /// every period must be integrated, a ping loop).
    CatchUp,
}

/// How the driver paces a loop.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Pace {
    /// The period T of the grid. Zero: back to back, each cycle as soon as the previous one
    /// ended (a lock-step loop, whose cycle waits for its peer itself).
    pub period: Nanos,
    /// How to wait for each deadline.
    pub wait: WaitMode,
    /// How long a hybrid wait spins before each deadline.
    pub spin: Nanos,
    /// What to do after a late cycle.
    pub behind: Behind,
}

/// When the driver ends a loop, apart from the termination flag and the loop's own reasons.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Limits {
    /// At most this many cycles (None: no limit).
    pub cycles: Option<u64>,
    /// At most this long from the start of [`drive`] (None: no limit).
    pub duration: Option<Nanos>,
}

/// Why a driven loop ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum End<S> {
    /// SIGINT or SIGTERM arrived ([`realtime::termination_requested`]).
    Signal,
    /// [`Limits::cycles`] cycles ran.
    CycleLimit,
    /// [`Limits::duration`] passed.
    TimeLimit,
    /// The loop stopped itself ([`Periodic::stop_before`] or [`Flow::Stop`]).
    Stopped(S),
}

/// How a driven loop went: why it ended and how many cycles ran.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Ran<S> {
    /// Why it ended.
    pub end: End<S>,
    /// Cycles run (calls of [`Periodic::cycle`]).
    pub cycles: u64,
}

/// Runs `lp` on the deadline grid `first + j·pace.period` until it ends (see the module doc):
/// before each wait the termination flag, the limits and [`Periodic::stop_before`] are checked,
/// in that order; a wait that returns early (a signal) goes round to those checks again; after
/// each cycle the next deadline is taken ([`Flow`], [`Behind`]) and then a [`Flow::Stop`] ends
/// the loop, so that the deadlines a last late cycle passed over are counted too.
///
/// # Allocation
/// None: the driver itself keeps a few integers on the stack; the loop's own calls are what
/// its implementation makes them.
pub fn drive<L: Periodic + ?Sized>(
    lp: &mut L,
    first: Nanos,
    pace: &Pace,
    limits: &Limits,
) -> Ran<L::Stop> {
    let started = limits.duration.map(|_| realtime::now());
    let mut deadline = first;
    let mut cycles = 0;
    let end = loop {
        if realtime::termination_requested() {
            break End::Signal;
        }
        if limits.cycles.is_some_and(|max| cycles >= max) {
            break End::CycleLimit;
        }
        if let (Some(limit), Some(t0)) = (limits.duration, started)
            && realtime::now() - t0 > limit
        {
            break End::TimeLimit;
        }
        if let Some(stop) = lp.stop_before(cycles) {
            break End::Stopped(stop);
        }
        let wake = realtime::wait_until(deadline, pace.wait, pace.spin);
        if wake < deadline {
            // Woken early by a signal: go round and look at the flag.
            continue;
        }
        let flow = lp.cycle(cycles, deadline, wake);
        cycles += 1;
        deadline = match flow {
            Flow::MoveTo(next) => next,
            Flow::Next | Flow::Stop(_) => deadline + pace.period,
        };
        if pace.behind == Behind::Skip && pace.period.0 > 0 {
            let behind = realtime::now() - deadline;
            if behind.0 > 0 {
                let skipped = behind.0 / pace.period.0 + 1;
                deadline = deadline + pace.period.times(skipped);
                lp.skipped(skipped as u64);
            }
        }
        if let Flow::Stop(stop) = flow {
            break End::Stopped(stop);
        }
    };
    Ran { end, cycles }
}
