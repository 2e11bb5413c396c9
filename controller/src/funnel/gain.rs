//! The funnel gain α(s) = 1/(1 − s) of `docs/method.md` §5 (funnel feedback) with a defined
//! sampled-data behaviour at and beyond the funnel boundary.
//!
//! In continuous time the funnel variables never reach s = ‖e_k‖² = 1. A sampled law can
//! measure s ≥ 1 (a sample after an excursion, noise, a model residual): then α would divide by
//! zero or change sign. [`FunnelGain::eval`] instead returns the saturated value `alpha_max` for
//! every s above `s_max = 1 − 1/alpha_max` (including s ≥ 1 and NaN), sets
//! [`ControlStatus::GAIN_SATURATED`], and for s ≥ 1 also [`ControlStatus::FUNNEL_BREACH`]. The
//! law keeps pushing towards the funnel centre with its largest gain, and the recording shows it.

use funnelrt_shared::signals::ControlStatus;

/// α(s) = 1/(1 − s) on [0, s_max], saturated at `alpha_max` above (`docs/funnel-feedback.md` §5).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FunnelGain {
    alpha_max: f64,
    s_max: f64,
}

impl FunnelGain {
    /// A gain that saturates at `alpha_max` (> 1, checked by `ControlSpec::validate`).
    pub fn new(alpha_max: f64) -> Self {
        debug_assert!(alpha_max > 1.0, "alpha_max = {alpha_max} must exceed 1");
        Self {
            alpha_max,
            s_max: 1.0 - 1.0 / alpha_max,
        }
    }

    /// The saturation value.
    pub fn alpha_max(&self) -> f64 {
        self.alpha_max
    }

    /// α(s) for s = ‖e‖² of a funnel variable, flags into `status`. Never NaN, never infinite.
    ///
    /// # Allocation
    /// None.
    #[inline]
    pub fn eval(&self, s: f64, status: &mut ControlStatus) -> f64 {
        if s <= self.s_max {
            // s ≥ 0 always (a squared norm); 1/(1 − s) ≤ alpha_max here.
            1.0 / (1.0 - s)
        } else {
            if s >= 1.0 || s.is_nan() {
                status.insert(ControlStatus::FUNNEL_BREACH);
            }
            status.insert(ControlStatus::GAIN_SATURATED);
            self.alpha_max
        }
    }
}

impl FunnelGain {
    /// α(e²) e for a scalar funnel variable, continued beyond s_max by the saturated value
    /// α_max √s_max sign(e): bounded by α_max for every input, 0 for NaN (with the breach
    /// flagged).
    ///
    /// # Allocation
    /// None.
    #[inline]
    pub fn scaled(&self, e: f64, status: &mut ControlStatus) -> f64 {
        let s = e * e;
        let a = self.eval(s, status);
        if s <= self.s_max {
            a * e
        } else if e.is_nan() {
            0.0
        } else {
            a * self.s_max.sqrt() * e.signum()
        }
    }

    /// α(‖e‖²) e for a vector funnel variable, saturated like [`Self::scaled`] along e.
    ///
    /// # Allocation
    /// None.
    #[inline]
    pub fn scaled_vector<const K: usize>(
        &self,
        e: &funnelrt_shared::model::Vector<K>,
        status: &mut ControlStatus,
    ) -> funnelrt_shared::model::Vector<K> {
        let s = e.norm_squared();
        let a = self.eval(s, status);
        if s <= self.s_max {
            e * a
        } else if !s.is_finite() {
            funnelrt_shared::model::Vector::<K>::zeros()
        } else {
            e * (a * (self.s_max / s).sqrt())
        }
    }
}

/// The gain function A(e) = e/(1 − e²) = α(e²) e of a chain's top level, for a sampled law
/// (`docs/funnel-feedback.md` §6). Per sample the top level moves by e ← e − T ω k A(e) + drift,
/// whose local factor is 1 − T ω k A′(e), A′(e) = (1 + e²)/(1 − e²)². Inside the *linear point*
/// e* (where T ω k A′(e*) reaches the contraction limit) the gain is the continuous-time A; beyond,
/// A continues along its tangent at e*, so the sampled top level contracts at every value
/// (factor ≥ 1 − limit) instead of flipping sign per sample; beyond |e| = 1 (a breach) it
/// stays at its boundary value, so the input is bounded. Beyond e* the step reports
/// [`ControlStatus::GAIN_SATURATED`], at |e| ≥ 1 also [`ControlStatus::FUNNEL_BREACH`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TopLevelGain {
    linear_point: f64,
    value: f64,
    slope: f64,
}

/// A(e) = e/(1 − e²), the chain's gain function (`docs/funnel-feedback.md` §4).
pub fn chain_gain(e: f64) -> f64 {
    e / (1.0 - e * e)
}

/// A′(e) = (1 + e²)/(1 − e²)², its derivative.
pub fn chain_gain_slope(e: f64) -> f64 {
    let d = 1.0 - e * e;
    (1.0 + e * e) / (d * d)
}

/// The e in [0, 1) with A′(e) = `slope` (≥ 1; A′ is increasing on [0, 1)).
pub fn chain_gain_slope_inverse(slope: f64) -> f64 {
    first_reaching(slope, chain_gain_slope)
}

/// The smallest e in [0, 1) at which the increasing `f` reaches `target` (1 if it never does),
/// by bisection to round-off.
pub fn first_reaching(target: f64, f: impl Fn(f64) -> f64) -> f64 {
    let (mut lo, mut hi) = (0.0f64, 1.0f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if f(mid) < target {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    hi
}

impl TopLevelGain {
    /// The top-level gain that follows A up to the linear point e* in (0, 1).
    pub fn new(linear_point: f64) -> Self {
        debug_assert!(linear_point > 0.0 && linear_point < 1.0);
        Self {
            linear_point,
            value: chain_gain(linear_point),
            slope: chain_gain_slope(linear_point),
        }
    }

    /// The linear point e*.
    pub fn linear_point(&self) -> f64 {
        self.linear_point
    }

    /// The gain function at e (odd, increasing, finite for finite e; 0 with the breach flagged
    /// for NaN).
    ///
    /// # Allocation
    /// None.
    #[inline]
    pub fn scaled(&self, e: f64, status: &mut ControlStatus) -> f64 {
        let a = e.abs();
        if a <= self.linear_point {
            return chain_gain(e);
        }
        status.insert(ControlStatus::GAIN_SATURATED);
        if a >= 1.0 || a.is_nan() {
            status.insert(ControlStatus::FUNNEL_BREACH);
        }
        if e.is_nan() {
            return 0.0;
        }
        // Beyond the boundary (a measured breach, outside every guarantee) the value stays at
        // its boundary value: the input stays bounded whatever the measurement.
        e.signum() * (self.value + self.slope * (a.min(1.0) - self.linear_point))
    }
}

/// How often the boundary behaviour of [`FunnelGain`] was used: warning counters in the manner of
/// MuJoCo's `mjData.warning`, read after a run.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct FunnelCounters {
    /// Steps in which a funnel variable was measured on or outside its boundary.
    pub breaches: u64,
    /// Steps in which α was saturated.
    pub saturations: u64,
    /// Steps with a non-finite measurement (safe input commanded).
    pub bad_measurements: u64,
    /// Steps outside the time range of the law's reference schedule.
    pub outside_schedule: u64,
}

impl FunnelCounters {
    /// Counts the bits of one step's status.
    pub fn record(&mut self, status: ControlStatus) {
        self.breaches += u64::from(status.contains(ControlStatus::FUNNEL_BREACH));
        self.saturations += u64::from(status.contains(ControlStatus::GAIN_SATURATED));
        self.bad_measurements += u64::from(status.contains(ControlStatus::BAD_MEASUREMENT));
        self.outside_schedule += u64::from(status.contains(ControlStatus::OUTSIDE_TABLE));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn alpha_is_one_over_one_minus_s_inside_and_saturated_finite_outside() {
        let g = FunnelGain::new(100.0);
        let mut st = ControlStatus::OK;
        assert_eq!(g.eval(0.0, &mut st), 1.0);
        assert!((g.eval(0.5, &mut st) - 2.0).abs() < 1e-15);
        assert_eq!(st, ControlStatus::OK);
        assert_eq!(g.eval(0.995, &mut st), 100.0);
        assert!(st.contains(ControlStatus::GAIN_SATURATED));
        assert!(!st.contains(ControlStatus::FUNNEL_BREACH));
        for s in [1.0, 1.5, f64::INFINITY, f64::NAN] {
            let mut st = ControlStatus::OK;
            let a = g.eval(s, &mut st);
            assert_eq!(a, 100.0, "s = {s}");
            assert!(st.contains(ControlStatus::FUNNEL_BREACH));
            assert!(st.contains(ControlStatus::GAIN_SATURATED));
        }
    }

    #[test]
    fn scaled_variable_is_continuous_at_saturation_and_bounded_beyond() {
        let g = FunnelGain::new(100.0);
        let mut st = ControlStatus::OK;
        let edge = (1.0f64 - 1.0 / 100.0).sqrt();
        let below = g.scaled(edge * (1.0 - 1e-12), &mut st);
        let above = g.scaled(edge * (1.0 + 1e-12), &mut st);
        assert!((below - above).abs() < 1e-6 * below);
        for e in [1.0, -3.0, 1e300, f64::INFINITY, f64::NEG_INFINITY] {
            let x = g.scaled(e, &mut st);
            assert!(
                x.is_finite() && x.abs() <= 100.0 && x * e > 0.0,
                "e = {e}: {x}"
            );
        }
        assert_eq!(g.scaled(f64::NAN, &mut st), 0.0);
        let v = funnelrt_shared::model::Vector::<2>::new(3.0, -4.0);
        let x = g.scaled_vector(&v, &mut st);
        assert!(
            (x.norm() - 100.0 * edge).abs() < 1e-12
                && (x.normalize() - v.normalize()).norm() < 1e-12
        );
    }

    #[test]
    fn the_top_level_gain_follows_a_inside_and_its_tangent_beyond_the_linear_point() {
        let g = TopLevelGain::new(0.6);
        let mut st = ControlStatus::OK;
        assert_eq!(g.scaled(0.3, &mut st), chain_gain(0.3));
        assert_eq!(st, ControlStatus::OK);
        // Slope beyond e* by a difference quotient equals A'(e*); continuous at e*.
        let h = 1e-6;
        let slope = (g.scaled(0.9 + h, &mut st) - g.scaled(0.9 - h, &mut st)) / (2.0 * h);
        assert!((slope - chain_gain_slope(0.6)).abs() < 1e-6, "{slope}");
        let jump = g.scaled(0.6 + 1e-12, &mut st) - g.scaled(0.6, &mut st);
        assert!(jump.abs() < 1e-9);
        assert!(st.contains(ControlStatus::GAIN_SATURATED));
        assert!(!st.contains(ControlStatus::FUNNEL_BREACH));
        assert_eq!(g.scaled(-2.0, &mut st), -g.scaled(2.0, &mut st));
        assert!(st.contains(ControlStatus::FUNNEL_BREACH));
        assert_eq!(
            g.scaled(1e300, &mut st),
            g.scaled(1.0, &mut st),
            "bounded beyond 1"
        );
        assert_eq!(g.scaled(f64::NAN, &mut st), 0.0);
        // A' by central differences, and its inverse.
        let e = 0.7;
        let fd = (chain_gain(e + h) - chain_gain(e - h)) / (2.0 * h);
        assert!((fd - chain_gain_slope(e)).abs() < 1e-6);
        assert!((chain_gain_slope_inverse(chain_gain_slope(e)) - e).abs() < 1e-12);
    }

    #[test]
    fn the_sampled_top_level_settles_with_the_linear_continuation_and_flips_without_it() {
        // e <- e - T w k A(e) + drift per sample: the operating point where T w k A(e) = drift.
        // At T w k = 0.6 (B at 80 Hz) with drift 0.6 * 1.2 the point e = A^-1(1.2) = 0.63 has
        // local factor 1 - 0.6 A'(0.63) = -1.29: the pure A oscillates with growing amplitude;
        // the top-level gain with its linear point at T w k A'(e*) = 1.5 settles.
        let (twk, drift) = (0.6, 0.6 * 1.2);
        let top = TopLevelGain::new(chain_gain_slope_inverse(1.5 / twk));
        let mut st = ControlStatus::OK;
        let (mut pure, mut sampled) = (0.0f64, 0.0f64);
        let mut pure_swing = 0.0f64;
        for n in 0..400 {
            let next = pure - twk * chain_gain(pure.clamp(-0.999, 0.999)) + drift;
            if n > 300 {
                pure_swing = pure_swing.max((next - pure).abs());
            }
            pure = next.clamp(-0.999, 0.999);
            sampled += -twk * top.scaled(sampled, &mut st) + drift;
        }
        let residual = -twk * top.scaled(sampled, &mut st) + drift;
        assert!(
            residual.abs() < 1e-12,
            "sampled top level still moves by {residual}"
        );
        assert!(pure_swing > 0.1, "pure A settled (swing {pure_swing})");
    }
}
