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
    /// Round trip bridge → peer bridge → bridge through zenoh, p50 (µs).
    pub round_trip_p50_us: f64,
    /// p99 (µs).
    pub round_trip_p99_us: f64,
    /// Largest (µs).
    pub round_trip_max_us: f64,
    /// The final estimate of peer clock − local clock (ns), from the least delayed exchange of
    /// the last window.
    pub offset_ns: Option<i64>,
    /// Spread of the estimates over the run: the smallest and largest per-window estimate
    /// minus the final one (ns); the error bound of each is half its round trip.
    pub offset_spread_ns: Option<[i64; 2]>,
    /// Half the round trip of the final estimate's exchange: its error bound (µs).
    pub offset_bound_us: Option<f64>,
}

fn quantile(sorted: &[i64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i] as f64 / 1e3
}

impl ClockReport {
    /// The figures of `exchanges` (in order), the estimate being the least delayed of each
    /// window of `window`.
    pub fn of(exchanges: &[Exchange], window: usize) -> Self {
        let mut rtt: Vec<i64> = exchanges.iter().map(Exchange::round_trip).collect();
        rtt.sort_unstable();
        let estimates: Vec<Exchange> = exchanges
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
    /// Why it ended.
    pub end_reason: String,
    /// Real-time settings that could not be applied.
    pub rt_warnings: Vec<String>,
}
