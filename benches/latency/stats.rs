//! One measured row: an HDR histogram of every sample (ns) and the summary the JSON carries.

use hdrhistogram::Histogram;

/// The largest value a histogram records exactly (ns): 60 s. Larger samples saturate there.
const HIGHEST_NS: u64 = 60_000_000_000;

/// A fresh histogram with 3 significant digits from 1 ns to 60 s. Its counts array is
/// allocated here, once, so recording in a measurement loop does not allocate.
pub fn histogram() -> Histogram<u64> {
    Histogram::new_with_bounds(1, HIGHEST_NS, 3).expect("static histogram bounds are valid")
}

/// Records one sample in ns; negative values (a wake before its deadline) count as 0.
#[inline]
pub fn record(h: &mut Histogram<u64>, ns: i64) {
    h.saturating_record(ns.max(0) as u64);
}

/// The scheduling class a row ran under, as obtained (not as requested).
#[derive(Clone, Debug)]
pub struct Policy(pub String);

/// One measured row of the run.
pub struct Row {
    /// Stable name, e.g. `rtt_atomic` (the JSON key the issue fixes).
    pub name: String,
    /// Every sample.
    pub hist: Histogram<u64>,
    /// Scheduling policy of the measured thread(s).
    pub policy: Policy,
    /// Extra facts of this row (deadline misses, skipped periods, payload sizes), as JSON.
    pub extra: serde_json::Map<String, serde_json::Value>,
    /// Histograms of the parts each sample consists of (e.g. the legs of a round trip), by
    /// name; the JSON carries their p50 and p99 as `<name>_p50_ns`, `<name>_p99_ns`.
    pub parts: Vec<(&'static str, Histogram<u64>)>,
}

impl Row {
    /// A row with no extra facts yet.
    pub fn new(name: &str, hist: Histogram<u64>, policy: Policy) -> Self {
        Self {
            name: name.to_string(),
            hist,
            policy,
            extra: serde_json::Map::new(),
            parts: Vec::new(),
        }
    }

    /// Adds the histogram of one part of every sample.
    pub fn with_part(mut self, name: &'static str, hist: Histogram<u64>) -> Self {
        self.parts.push((name, hist));
        self
    }

    /// Adds one extra fact.
    pub fn with(mut self, key: &str, value: impl Into<serde_json::Value>) -> Self {
        self.extra.insert(key.to_string(), value.into());
        self
    }

    /// The value at quantile `q` (0..=1), in ns.
    pub fn q(&self, q: f64) -> u64 {
        self.hist.value_at_quantile(q)
    }

    /// Median, ns.
    pub fn p50(&self) -> u64 {
        self.q(0.5)
    }

    /// 99th percentile, ns.
    pub fn p99(&self) -> u64 {
        self.q(0.99)
    }

    /// 99.9th percentile, ns.
    pub fn p999(&self) -> u64 {
        self.q(0.999)
    }

    /// p50, p99, p99.9 and max, formatted for the tables.
    pub fn summary(&self) -> [String; 4] {
        [self.p50(), self.p99(), self.p999(), self.hist.max()].map(fmt_ns)
    }

    /// The JSON object of this row: the fields the issue names plus policy and extras.
    pub fn to_json(&self) -> serde_json::Value {
        let mut m = serde_json::Map::new();
        m.insert("name".into(), self.name.clone().into());
        m.insert("p50_ns".into(), self.p50().into());
        m.insert("p99_ns".into(), self.p99().into());
        m.insert("p999_ns".into(), self.p999().into());
        m.insert("max_ns".into(), self.hist.max().into());
        m.insert("min_ns".into(), self.hist.min().into());
        m.insert("mean_ns".into(), (self.hist.mean().round() as u64).into());
        m.insert("count".into(), self.hist.len().into());
        m.insert("policy".into(), self.policy.0.clone().into());
        for (k, v) in &self.extra {
            m.insert(k.clone(), v.clone());
        }
        for (part, h) in &self.parts {
            m.insert(format!("{part}_p50_ns"), h.value_at_quantile(0.5).into());
            m.insert(format!("{part}_p99_ns"), h.value_at_quantile(0.99).into());
        }
        serde_json::Value::Object(m)
    }
}

/// Adds the samples of `segment` to `merged`, another segment of the same row; a failed
/// segment fails the row (the first failure is kept).
pub fn merge(merged: &mut Result<Row, String>, segment: Result<Row, String>) {
    match (merged.as_mut(), segment) {
        (Ok(row), Ok(seg)) => {
            let added = row
                .parts
                .iter_mut()
                .zip(&seg.parts)
                .try_for_each(|((_, h), (_, s))| h.add(s))
                .and_then(|()| row.hist.add(&seg.hist));
            if let Err(e) = added {
                *merged = Err(format!("merging segments: {e}"));
            }
        }
        (Ok(_), Err(e)) => *merged = Err(e),
        (Err(_), _) => {}
    }
}

/// Formats ns for the printed tables: `812 ns`, `13.2 µs`, `1.52 ms`.
pub fn fmt_ns(ns: u64) -> String {
    match ns {
        0..=9_999 => format!("{ns} ns"),
        10_000..=999_999 => format!("{:.1} µs", ns as f64 / 1e3),
        _ => format!("{:.2} ms", ns as f64 / 1e6),
    }
}
