//! `timing.json` of a real-time run, from the controller's cycle log (`controller.csv`) and the
//! plant's log: loop-period histogram, wake-up lateness, deadline misses, state-to-input
//! latency. Percentiles by hdrhistogram (3 significant digits).

use std::collections::HashMap;
use std::io::{self, BufRead};
use std::path::Path;

use hdrhistogram::Histogram;
use serde::Serialize;

/// Percentiles of one quantity (µs).
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Percentiles {
    /// Number of values.
    pub count: u64,
    /// Smallest (µs).
    pub min_us: f64,
    /// Median (µs).
    pub p50_us: f64,
    /// 99th percentile (µs).
    pub p99_us: f64,
    /// 99.9th percentile (µs).
    pub p99_9_us: f64,
    /// Largest (µs).
    pub max_us: f64,
}

impl Percentiles {
    fn of(h: &Histogram<u64>) -> Self {
        let us = |ns: u64| ns as f64 / 1000.0;
        Self {
            count: h.len(),
            min_us: us(h.min()),
            p50_us: us(h.value_at_quantile(0.5)),
            p99_us: us(h.value_at_quantile(0.99)),
            p99_9_us: us(h.value_at_quantile(0.999)),
            max_us: us(h.max()),
        }
    }
}

/// One bin of the loop-period histogram.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Bin {
    /// Lower edge (µs).
    pub from_us: f64,
    /// Upper edge (µs).
    pub to_us: f64,
    /// Periods in the bin.
    pub count: u64,
}

/// `timing.json`.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct TimingReport {
    /// Nominal control period (µs).
    pub period_us: f64,
    /// Controller cycles.
    pub cycles: u64,
    /// Deadline misses as the controller counted them: inputs published after the next
    /// deadline plus deadlines skipped after waking more than a period late.
    pub deadline_misses: u64,
    /// Of these, the inputs published after the next deadline (from the cycle log).
    pub late_publishes: u64,
    /// Wake-up lateness: wake − deadline.
    pub lateness: Percentiles,
    /// Time between consecutive wake-ups.
    pub period: Percentiles,
    /// Histogram of the time between consecutive wake-ups (10 µs bins; the first and last
    /// bins are open-ended).
    pub period_histogram: Vec<Bin>,
    /// Time from waking to publishing the input (law and IPC).
    pub compute: Percentiles,
    /// From the plant publishing a state to the controller publishing the input answering it.
    pub state_to_input: Percentiles,
    /// Plant periods whose input did not answer the state just published (applied late).
    pub late_inputs: Option<u64>,
    /// Plant periods with the safe input.
    pub safe_steps: Option<u64>,
    /// `--two-hosts` only: the link between the hosts as the bridges measured it (round trip,
    /// the plant host's estimate of the controller host's clock against the true offset of
    /// the test hosts, what each bridge carried; `docs/protocol.md`, "Two hosts").
    #[serde(skip_serializing_if = "Option::is_none")]
    pub two_hosts: Option<serde_json::Value>,
}

/// Reads the named integer columns of a CSV with a header (empty fields are skipped).
fn read_columns(path: &Path, names: &[&str]) -> io::Result<Vec<Vec<Option<i64>>>> {
    let file = io::BufReader::new(std::fs::File::open(path)?);
    let mut lines = file.lines();
    let header = lines.next().transpose()?.unwrap_or_default();
    let index: HashMap<&str, usize> = header.split(',').enumerate().map(|(i, h)| (h, i)).collect();
    let cols: Vec<usize> = names
        .iter()
        .map(|n| {
            index.get(n).copied().ok_or_else(|| {
                io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("{}: no column `{n}`", path.display()),
                )
            })
        })
        .collect::<io::Result<_>>()?;
    let mut out = vec![Vec::new(); names.len()];
    for line in lines {
        let line = line?;
        let fields: Vec<&str> = line.split(',').collect();
        for (o, &c) in out.iter_mut().zip(&cols) {
            o.push(fields.get(c).and_then(|f| f.parse().ok()));
        }
    }
    Ok(out)
}

fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, 60_000_000_000, 3).expect("valid bounds")
}

/// Builds the timing report from `controller.csv` and, when present, `controller.json` and
/// `plant.json`.
pub fn timing_report(dir: &Path, period_ns: i64) -> io::Result<TimingReport> {
    let names = [
        "deadline_ns",
        "wake_ns",
        "publish_ns",
        "state_seq",
        "state_stamp_ns",
    ];
    // A controller killed before writing its log leaves none: its figures are then empty (0
    // cycles), the plant's still count.
    let cols = match read_columns(&dir.join("controller.csv"), &names) {
        Err(e) if e.kind() == io::ErrorKind::NotFound => vec![Vec::new(); names.len()],
        other => other?,
    };
    let (deadline, wake, publish, seq, stamp) = (&cols[0], &cols[1], &cols[2], &cols[3], &cols[4]);
    let (mut lateness, mut period, mut compute, mut s2i) =
        (histogram(), histogram(), histogram(), histogram());
    let mut misses = 0;
    let mut last_seq = None;
    let bin = 10_000i64;
    let (lo, hi) = (period_ns - 20 * bin, period_ns + 20 * bin);
    let mut bins = vec![0u64; 42];
    for k in 0..wake.len() {
        let (Some(d), Some(w), Some(p)) = (deadline[k], wake[k], publish[k]) else {
            continue;
        };
        lateness.saturating_record((w - d).max(0) as u64);
        compute.saturating_record((p - w).max(0) as u64);
        if p > d + period_ns {
            misses += 1;
        }
        if k > 0
            && let Some(w0) = wake[k - 1]
        {
            let dt = w - w0;
            period.saturating_record(dt.max(0) as u64);
            let b = if dt < lo {
                0
            } else if dt >= hi {
                41
            } else {
                1 + ((dt - lo) / bin) as usize
            };
            bins[b] += 1;
        }
        if let (Some(s), Some(st)) = (seq[k], stamp[k])
            && last_seq != Some(s)
        {
            s2i.saturating_record((p - st).max(0) as u64);
            last_seq = Some(s);
        }
    }
    let edge = |i: usize| (lo + (i as i64 - 1) * bin) as f64 / 1000.0;
    let period_histogram = bins
        .iter()
        .enumerate()
        .filter(|(_, c)| **c > 0)
        .map(|(i, &count)| Bin {
            from_us: if i == 0 { 0.0 } else { edge(i) },
            to_us: if i == 41 { f64::INFINITY } else { edge(i + 1) },
            count,
        })
        .collect();
    let plant: Option<serde_json::Value> = std::fs::read_to_string(dir.join("plant.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok());
    let plant_field = |name: &str| plant.as_ref().and_then(|p| p[name].as_u64());
    let controller: Option<serde_json::Value> =
        std::fs::read_to_string(dir.join("controller.json"))
            .ok()
            .and_then(|t| serde_json::from_str(&t).ok());
    let counted = controller
        .as_ref()
        .and_then(|c| c["deadline_misses"].as_u64())
        .unwrap_or(misses);
    Ok(TimingReport {
        period_us: period_ns as f64 / 1000.0,
        cycles: wake.len() as u64,
        deadline_misses: counted,
        late_publishes: misses,
        lateness: Percentiles::of(&lateness),
        period: Percentiles::of(&period),
        period_histogram,
        compute: Percentiles::of(&compute),
        state_to_input: Percentiles::of(&s2i),
        late_inputs: plant_field("late_inputs"),
        safe_steps: plant_field("safe_steps"),
        two_hosts: None,
    })
}
