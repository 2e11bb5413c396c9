//! The figures of one draw × controller, computed sample by sample while the loop runs (no
//! recording is kept): those of `summary.json` a sweep reports, whether the true error stayed
//! inside the funnel, whether the loop was lost and whether the law had warned first.

use funnelrt_shared::signals::ControlStatus;

use crate::record::{Sample, SampleSink};

/// A loop counts as lost once ‖e‖ exceeds this multiple of the funnel radius.
pub const LOST_FACTOR: f64 = 10.0;

/// The status bits by which a law says it is losing the loop: its gain at the cap, its own
/// funnel variable on the boundary, or the safe input (bad or stale measurement).
pub const WARNING_BITS: u32 = ControlStatus::GAIN_SATURATED.0
    | ControlStatus::FUNNEL_BREACH.0
    | ControlStatus::BAD_MEASUREMENT.0
    | ControlStatus::STALE_MEASUREMENT.0;

/// Running figures of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DrawStats {
    /// max ‖e‖ (m), NaN once a non-finite error was seen.
    pub max_e: f64,
    /// min (1 − ‖e‖/radius), NaN once a non-finite error was seen.
    pub min_margin: f64,
    /// Σ ‖u_fb‖² over the samples.
    pub sum_ufb2: f64,
    /// Samples seen.
    pub samples: u64,
    /// max ‖u‖.
    pub max_u: f64,
    /// First sample time with ‖e‖ > [`LOST_FACTOR`]·radius or non-finite (s).
    pub t_lost: Option<f64>,
    /// First sample time with a [`WARNING_BITS`] status (s).
    pub t_warned: Option<f64>,
    /// Samples at which the law reported a level of its funnel breached (`funnel_breaches`
    /// of `summary.json`).
    pub breaches: u64,
}

impl Default for DrawStats {
    fn default() -> Self {
        Self {
            max_e: 0.0,
            min_margin: f64::INFINITY,
            sum_ufb2: 0.0,
            samples: 0,
            max_u: 0.0,
            t_lost: None,
            t_warned: None,
            breaches: 0,
        }
    }
}

fn nan_max(a: f64, b: f64) -> f64 {
    if a.is_nan() || b.is_nan() {
        f64::NAN
    } else {
        a.max(b)
    }
}

impl<const N: usize, const M: usize> SampleSink<N, M> for DrawStats {
    fn push_sample(&mut self, s: &Sample<'_, N, M>) {
        let e = (s.y - s.y_ref).norm();
        let margin = 1.0 - e / s.funnel;
        self.max_e = nan_max(self.max_e, e);
        self.min_margin = if margin.is_nan() || self.min_margin.is_nan() {
            f64::NAN
        } else {
            self.min_margin.min(margin)
        };
        let ufb = s.command.u_fb.norm();
        self.sum_ufb2 += ufb * ufb;
        self.max_u = nan_max(self.max_u, s.command.u.norm());
        self.samples += 1;
        let within = e <= LOST_FACTOR * s.funnel; // false for NaN
        if self.t_lost.is_none() && !within {
            self.t_lost = Some(s.t);
        }
        self.breaches += u64::from(s.command.status.contains(ControlStatus::FUNNEL_BREACH));
        if self.t_warned.is_none() && s.command.status.0 & WARNING_BITS != 0 {
            self.t_warned = Some(s.t);
        }
    }
}

impl DrawStats {
    /// RMS of ‖u_fb‖ over the samples.
    pub fn rms_ufb(&self) -> f64 {
        (self.sum_ufb2 / self.samples.max(1) as f64).sqrt()
    }
}

/// What a sweep row reports of one run.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// The running figures.
    pub stats: DrawStats,
    /// The run reached the end of the horizon (false: the plant failed, or the drawn plant
    /// could not be set up, `stats` then cover what ran).
    pub completed: bool,
    /// The true error stayed inside the funnel at every sample of a completed run.
    pub held: bool,
    /// ‖e‖ went beyond [`LOST_FACTOR`] times the funnel, or the run did not complete.
    pub lost: bool,
    /// The law raised a warning status ([`WARNING_BITS`]) at or before the loss (at any
    /// sample, for a run that was not lost).
    pub warned: bool,
    /// When the loop was lost (s), if it was.
    pub t_lost: Option<f64>,
    /// The run certificate's verdict (`certificate.covered`) in a falsification sweep, for the
    /// funnel controllers; `None` otherwise.
    pub covered: Option<bool>,
    /// The first claim of the certificate that does not hold (its label, e.g. `(N)`), for a
    /// run judged not covered; `None` otherwise.
    pub refused_by: Option<&'static str>,
}

impl Outcome {
    /// The outcome of a run with figures `stats`; `failed_at`: the time the plant failed (s),
    /// if it did (the draw's setup failing counts as failing at t0 = `t0`).
    pub fn new(stats: DrawStats, failed_at: Option<f64>) -> Self {
        let completed = failed_at.is_none();
        let t_lost = match (stats.t_lost, failed_at) {
            (Some(a), Some(b)) => Some(a.min(b)),
            (a, b) => a.or(b),
        };
        let warned = match (stats.t_warned, t_lost) {
            (Some(w), Some(l)) => w <= l,
            (w, _) => w.is_some(),
        };
        Self {
            stats,
            completed,
            held: completed && stats.samples > 0 && stats.min_margin > 0.0,
            lost: t_lost.is_some(),
            warned,
            t_lost,
            covered: None,
            refused_by: None,
        }
    }

    /// Held the funnel and every level of it (no sample with `funnel_breaches`).
    pub fn held_levels(&self) -> bool {
        self.held && self.stats.breaches == 0
    }

    /// The certificate said covered but the run did not hold the funnel and every level: the
    /// count a falsification sweep must find 0.
    pub fn covered_but_failed(&self) -> bool {
        self.covered == Some(true) && !self.held_levels()
    }
}
