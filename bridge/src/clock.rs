//! The peer's clock, estimated over the round trip: no clock is shared between the hosts.
//!
//! Each bridge pings its peer at a fixed rate; the peer's bridge answers at once from its zenoh
//! callback with its receive and send times. From one exchange (local send t1, peer receive t2,
//! peer send t3, local receive t4), as in NTP,
//!
//! ```text
//! round trip  δ = (t4 − t1) − (t3 − t2)
//! offset      θ = ((t2 − t1) + (t3 − t4)) / 2      (peer clock − local clock)
//! ```
//!
//! θ is exact when both directions take the same time, and off by at most δ/2 otherwise; so the
//! estimate is the θ of the exchange with the smallest δ among the last [`WINDOW`] (the one
//! least delayed by queueing or scheduling). It follows a drifting clock, one window behind.

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicI64, Ordering};

use funnelrt_shared::time::Nanos;

/// Exchanges the estimate is the best of.
pub const WINDOW: usize = 16;

/// Exchanges needed before the estimate is used (before it, the bridge holds back the samples
/// that carry times, so that the plant never aligns to a guessed clock).
pub const SETTLE: usize = 8;

/// The times of one ping-pong exchange, ns on the clock of the host that took them.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Exchange {
    /// Local clock, ping sent.
    pub t1: i64,
    /// Peer clock, ping received.
    pub t2: i64,
    /// Peer clock, pong sent.
    pub t3: i64,
    /// Local clock, pong received.
    pub t4: i64,
}

impl Exchange {
    /// The round trip without the peer's turnaround time.
    pub fn round_trip(&self) -> i64 {
        (self.t4 - self.t1) - (self.t3 - self.t2)
    }

    /// Peer clock minus local clock, assuming equal delays both ways.
    pub fn offset(&self) -> i64 {
        ((self.t2 - self.t1) + (self.t3 - self.t4)) / 2
    }
}

/// What the estimator has seen: every exchange (up to a preallocated capacity) for the report.
struct History {
    window: [Exchange; WINDOW],
    count: usize,
    all: Vec<Exchange>,
}

/// The running estimate of the peer's clock, read lock-free by the sample path.
pub struct ClockEstimate {
    offset: AtomicI64,
    round_trip: AtomicI64,
    settled: AtomicBool,
    history: Mutex<History>,
}

impl ClockEstimate {
    /// An estimator that keeps up to `capacity` exchanges for the report (preallocated).
    pub fn new(capacity: usize) -> Self {
        Self {
            offset: AtomicI64::new(0),
            round_trip: AtomicI64::new(0),
            settled: AtomicBool::new(false),
            history: Mutex::new(History {
                window: [Exchange::default(); WINDOW],
                count: 0,
                all: Vec::with_capacity(capacity),
            }),
        }
    }

    /// Adds one exchange and updates the estimate (off the sample path: once per ping).
    pub fn add(&self, x: Exchange) {
        if x.round_trip() < 0 {
            return;
        }
        let mut h = self.history.lock().unwrap_or_else(|e| e.into_inner());
        let slot = h.count % WINDOW;
        h.window[slot] = x;
        h.count += 1;
        if h.all.len() < h.all.capacity() {
            h.all.push(x);
        }
        let used = h.count.min(WINDOW);
        let best = h.window[..used]
            .iter()
            .min_by_key(|e| e.round_trip())
            .copied()
            .unwrap_or(x);
        self.offset.store(best.offset(), Ordering::Release);
        self.round_trip.store(best.round_trip(), Ordering::Release);
        if h.count >= SETTLE {
            self.settled.store(true, Ordering::Release);
        }
    }

    /// Peer clock minus local clock, once [`SETTLE`] exchanges were seen.
    ///
    /// # Allocation
    /// None.
    pub fn offset(&self) -> Option<Nanos> {
        self.settled
            .load(Ordering::Acquire)
            .then(|| Nanos(self.offset.load(Ordering::Acquire)))
    }

    /// The round trip of the exchange the estimate comes from.
    pub fn best_round_trip(&self) -> Nanos {
        Nanos(self.round_trip.load(Ordering::Acquire))
    }

    /// Every exchange kept, in order.
    pub fn exchanges(&self) -> Vec<Exchange> {
        self.history
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .all
            .clone()
    }
}

/// Translates a sample's absolute times from the peer's clock into the local one.
pub trait Clocked {
    /// True when the sample carries absolute times (and so waits for a settled estimate).
    const HAS_TIMES: bool;
    /// Rewrites the absolute times, given peer clock minus local clock.
    fn to_local(&mut self, peer_minus_local: Nanos);
    /// The run's time the sample belongs to (the plant's `t`, the scenario's clock): the same
    /// on both hosts, so it dates the run's progress (`--progress`) without any clock.
    fn run_time(&self) -> Nanos;
}

impl Clocked for funnelrt_shared::msg::StateMsg {
    const HAS_TIMES: bool = true;
    fn to_local(&mut self, d: Nanos) {
        self.stamp = self.stamp - d;
    }
    fn run_time(&self) -> Nanos {
        self.t
    }
}

impl Clocked for funnelrt_shared::msg::ControlInput {
    const HAS_TIMES: bool = true;
    fn to_local(&mut self, d: Nanos) {
        self.deadline = self.deadline - d;
        self.stamp = self.stamp - d;
    }
    fn run_time(&self) -> Nanos {
        self.t
    }
}

impl Clocked for funnelrt_shared::msg::ControllerTelemetry {
    // Durations only (lateness, compute, period): nothing to translate.
    const HAS_TIMES: bool = false;
    fn to_local(&mut self, _: Nanos) {}
    fn run_time(&self) -> Nanos {
        self.t
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A peer 5 s ahead, delays 30 µs out and 50 µs back, a turnaround of 7 µs.
    fn exchange(t1: i64, out: i64, back: i64) -> Exchange {
        let ahead = 5_000_000_000;
        let t2 = t1 + out + ahead;
        let t3 = t2 + 7_000;
        Exchange {
            t1,
            t2,
            t3,
            t4: t3 - ahead + back,
        }
    }

    #[test]
    fn the_offset_is_exact_for_symmetric_delays_and_off_by_half_the_asymmetry() {
        let sym = exchange(1_000, 40_000, 40_000);
        assert_eq!(sym.round_trip(), 80_000);
        assert_eq!(sym.offset(), 5_000_000_000);
        let asym = exchange(1_000, 30_000, 50_000);
        assert_eq!(asym.round_trip(), 80_000);
        assert_eq!(asym.offset(), 5_000_000_000 - 10_000);
    }

    #[test]
    fn the_estimate_settles_and_takes_the_least_delayed_exchange() {
        let c = ClockEstimate::new(64);
        for k in 0..SETTLE as i64 - 1 {
            c.add(exchange(k * 10_000_000, 400_000 + k, 100_000));
            assert_eq!(c.offset(), None);
        }
        // The one exchange without queueing: symmetric 20 µs.
        c.add(exchange(99_000_000, 20_000, 20_000));
        assert_eq!(c.offset(), Some(Nanos(5_000_000_000)));
        assert_eq!(c.best_round_trip(), Nanos(40_000));
        // It ages out of the window after WINDOW more exchanges.
        for k in 0..WINDOW as i64 {
            c.add(exchange(200_000_000 + k * 10_000_000, 60_000, 60_000));
        }
        assert_eq!(c.best_round_trip(), Nanos(120_000));
        assert_eq!(c.exchanges().len(), SETTLE + WINDOW);
    }
}
