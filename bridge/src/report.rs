//! `bridge-<role>.json`: what a bridge carried and what it measured of the link and the peer's
//! clock.

use std::sync::atomic::Ordering;

use serde::Serialize;

use crate::clock::Exchange;
use crate::forward::ChannelStats;
use crate::wire::FrameReject;

/// One channel's counts.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ChannelReport {
    /// Service suffix (`plant_state`, `control_input`, `telemetry`).
    pub channel: String,
    /// "out" (local → peer) or "in" (peer → local).
    pub direction: String,
    /// Local samples put on zenoh.
    pub sent: u64,
    /// Of `sent`, those put by the zenoh callback of a received state (`crate::answer`).
    pub answered: u64,
    /// Frames received from the peer.
    pub received: u64,
    /// Received frames published locally.
    pub forwarded: u64,
    /// Received frames with times dropped before the clock estimate settled.
    pub before_sync: u64,
    /// Dropped frames by reason (`wire::FrameReject` names).
    pub rejected: serde_json::Map<String, serde_json::Value>,
    /// Failed receives, publishes or puts.
    pub io_faults: u64,
}

impl ChannelReport {
    /// The counts of `stats` now.
    pub fn of(channel: &str, direction: &str, stats: &ChannelStats) -> Self {
        let mut rejected = serde_json::Map::new();
        for (kind, n) in FrameReject::ALL.iter().zip(stats.rejected()) {
            rejected.insert(kind.name().into(), n.into());
        }
        Self {
            channel: channel.into(),
            direction: direction.into(),
            sent: stats.sent.load(Ordering::Relaxed),
            answered: stats.answered.load(Ordering::Relaxed),
            received: stats.received.load(Ordering::Relaxed),
            forwarded: stats.forwarded.load(Ordering::Relaxed),
            before_sync: stats.before_sync.load(Ordering::Relaxed),
            rejected,
            io_faults: stats.io_faults.load(Ordering::Relaxed),
        }
    }
}

/// The link and clock figures of the ping-pong exchanges.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct ClockReport {
    /// Exchanges completed.
    pub exchanges: usize,
    /// Round trip bridge → peer bridge → bridge through zenoh, p50 (µs), over the exchanges
    /// not held by an outage (`held_by_outage`).
    pub round_trip_p50_us: f64,
    /// p99 (µs), likewise.
    pub round_trip_p99_us: f64,
    /// Largest (µs), likewise.
    pub round_trip_max_us: f64,
    /// Silences of the link: gaps of more than [`SILENCE_PINGS`] ping periods between two
    /// answers received (a link outage, a dead peer bridge).
    pub outages: usize,
    /// The longest of them (ms; 0 without one).
    pub longest_silence_ms: f64,
    /// Exchanges whose ping was sent before the link fell silent or during the silence, and
    /// whose answer came after it: their round trip measured the outage, not the link, and is
    /// left out of the figures above (a 300 ms outage made p99 555 ms otherwise).
    pub held_by_outage: usize,
    /// The final estimate of peer clock − local clock (ns), from the least delayed exchange of
    /// the last window.
    pub offset_ns: Option<i64>,
    /// Spread of the estimates over the run: the smallest and largest per-window estimate
    /// minus the final one (ns); the error bound of each is half its round trip.
    pub offset_spread_ns: Option<[i64; 2]>,
    /// Half the round trip of the final estimate's exchange: its error bound (µs).
    pub offset_bound_us: Option<f64>,
}

/// Ping periods without an answer that make a silence of the link ([`ClockReport::outages`]).
pub const SILENCE_PINGS: i64 = 5;

fn quantile(sorted: &[i64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i] as f64 / 1e3
}

/// Which exchanges (in the order their answers came) an outage held: where two answers came
/// more than `silence` ns apart, the later one ends a silence, and it and every following
/// exchange pinged before it arrived were held. Also the number of silences and the longest.
fn held_by_outage(exchanges: &[Exchange], silence: i64) -> (Vec<bool>, usize, i64) {
    let (mut held, mut outages, mut longest) = (Vec::with_capacity(exchanges.len()), 0, 0);
    let mut silence_end = i64::MIN;
    for (i, x) in exchanges.iter().enumerate() {
        if let Some(prev) = i.checked_sub(1).map(|p| exchanges[p]) {
            let gap = x.t4 - prev.t4;
            if gap > silence {
                outages += 1;
                longest = longest.max(gap);
                silence_end = x.t4;
            }
        }
        held.push(x.t1 < silence_end);
    }
    (held, outages, longest)
}

impl ClockReport {
    /// The figures of `exchanges` (in order), pinged every `ping_period` ns, the estimate being
    /// the least delayed of each window of `window`.
    pub fn of(exchanges: &[Exchange], window: usize, ping_period: i64) -> Self {
        let (held, outages, longest) = held_by_outage(exchanges, SILENCE_PINGS * ping_period);
        let kept: Vec<Exchange> = exchanges
            .iter()
            .zip(&held)
            .filter(|(_, h)| !**h)
            .map(|(x, _)| *x)
            .collect();
        let mut rtt: Vec<i64> = kept.iter().map(Exchange::round_trip).collect();
        rtt.sort_unstable();
        let estimates: Vec<Exchange> = kept
            .chunks(window.max(1))
            .filter_map(|w| w.iter().min_by_key(|e| e.round_trip()).copied())
            .collect();
        let last = exchanges
            .len()
            .checked_sub(1)
            .map(|end| &exchanges[end + 1 - window.min(end + 1)..])
            .and_then(|w| w.iter().min_by_key(|e| e.round_trip()).copied());
        let offset_ns = last.map(|e| e.offset());
        let offset_spread_ns = offset_ns.map(|o| {
            let lo = estimates.iter().map(|e| e.offset() - o).min().unwrap_or(0);
            let hi = estimates.iter().map(|e| e.offset() - o).max().unwrap_or(0);
            [lo, hi]
        });
        Self {
            exchanges: exchanges.len(),
            round_trip_p50_us: quantile(&rtt, 0.5),
            round_trip_p99_us: quantile(&rtt, 0.99),
            round_trip_max_us: rtt.last().map_or(f64::NAN, |&v| v as f64 / 1e3),
            outages,
            longest_silence_ms: longest as f64 / 1e6,
            held_by_outage: held.iter().filter(|h| **h).count(),
            offset_ns,
            offset_spread_ns,
            offset_bound_us: last.map(|e| e.round_trip() as f64 / 2e3),
        }
    }
}

/// The whole report.
#[derive(Clone, Debug, Serialize, PartialEq)]
pub struct BridgeReport {
    /// `controller` or `plant`: the process on this bridge's host.
    pub role: String,
    /// iceoryx2 service prefix and zenoh key prefix.
    pub services: String,
    /// zenoh endpoints listened on.
    pub listen: Vec<String>,
    /// zenoh endpoints connected to.
    pub connect: Vec<String>,
    /// Poll interval of the outgoing channels (µs).
    pub poll_us: f64,
    /// Per channel and direction.
    pub channels: Vec<ChannelReport>,
    /// Link round trip and the peer's clock.
    pub clock: ClockReport,
    /// TCP connections the bridge reset because the link probe answered while zenoh was
    /// silent (`crate::relink`): each ended an outage at once instead of at TCP's next
    /// retransmission.
    pub link_resets: u64,
    /// Why it ended.
    pub end_reason: String,
    /// Real-time settings that could not be applied.
    pub rt_warnings: Vec<String>,
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Pings every 10 ms with a 50 µs round trip, the link silent from 1.0 s to 1.3 s: the
    /// pings of the silence (and the one just before it) are answered at 1.6 s, all at once,
    /// as TCP delivers them after its retransmission.
    fn run_with_an_outage() -> Vec<Exchange> {
        let ms = 1_000_000;
        (0..300)
            .map(|k| {
                let t1 = k * 10 * ms;
                let t4 = if (995 * ms..1600 * ms).contains(&t1) {
                    1600 * ms + k * 1000
                } else {
                    t1 + 50_000
                };
                Exchange {
                    t1,
                    t2: t1 + 25_000,
                    t3: t1 + 25_000,
                    t4,
                }
            })
            .collect()
    }

    #[test]
    fn an_outage_is_counted_and_left_out_of_the_round_trip_figures() {
        let x = run_with_an_outage();
        let r = ClockReport::of(&x, 16, 10_000_000);
        assert_eq!(r.outages, 1);
        assert!((r.longest_silence_ms - 610.0).abs() < 1.0, "{r:?}");
        // The 61 pings from 1.0 s to 1.6 s measured the outage.
        assert_eq!(r.held_by_outage, 61);
        assert_eq!(r.round_trip_p99_us, 50.0);
        assert_eq!(r.round_trip_max_us, 50.0);
        assert_eq!(r.offset_ns, Some(0));
        assert_eq!(r.offset_spread_ns, Some([0, 0]));
        // Without the rule the outage's pings poisoned p99 (what issue 27 saw: 555 ms).
        let mut all: Vec<i64> = x.iter().map(Exchange::round_trip).collect();
        all.sort_unstable();
        assert!(quantile(&all, 0.99) > 100_000.0);
    }

    #[test]
    fn a_link_without_an_outage_keeps_every_exchange() {
        let x: Vec<Exchange> = run_with_an_outage()
            .into_iter()
            .map(|e| Exchange {
                t4: e.t1 + 50_000,
                ..e
            })
            .collect();
        let r = ClockReport::of(&x, 16, 10_000_000);
        assert_eq!((r.outages, r.held_by_outage), (0, 0));
        assert_eq!(r.longest_silence_ms, 0.0);
    }
}
