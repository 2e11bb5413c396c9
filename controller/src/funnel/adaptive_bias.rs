//! A bias of the new output that follows the plant (`docs/funnel-feedback.md` §3b): an online
//! estimate ŵ of the sign-deciding coefficient w̃ = (w*ᵀd̂)/(p₀ᵀd̂) of the δy′ term a model
//! error puts into χ′, and the bias b(t) = clamp(w_target − ŵ, 0, b_max) through a critically
//! damped second-order filter, so that b, b′ and b″ are law states known exactly (the levels
//! stay the true derivatives of χ, and level 1 stays u-free).
//!
//! The estimator regresses the momentum observer's residual of χ′, ε = n r̂, on the regressor
//! φ = (κᵀδy′, (p₀ᵀd̂) cᵀδy′) (κ = (p₀ᵀd̂) d̂), both passed through the observer's own two
//! low-pass stages (φ) and the same high-pass (ε and φ), which removes the residual along the
//! reference (slow) and aligns the lags. Normalized gradient, projected onto the box
//! [w_lo, w_hi] of every component.
//!
//! With the momentum observer's third stage (`[control] smoothing_time_constant` > 0, 5 ms on
//! B) ε passes that stage too and φ does not, so ε lags φ by it: the lags are then not aligned.
//! The two were built on separate branches and merged; every figure of `docs/funnel-feedback.md`
//! §3b and `docs/robustness.md` §5 measured with both is with this lag. Passing φ through the
//! third stage as well, the consistent choice, was built and measured (§3b, the table of what
//! was tried): 875 of 1000 wide draws held against 876, moderate and the filed plant unchanged;
//! not kept, since the estimate's error is elsewhere (the regressor lacks the δy and δx terms).

use super::decay::DecayFactor;
use funnelrt_shared::model::Vector;
use funnelrt_shared::scenario::AdaptiveBiasSpec;

/// Why the adaptive bias cannot be used with a schedule: b_max λ ≥ 1 somewhere, where the
/// largest bias would cancel or reverse p.
#[derive(Clone, Copy, Debug, PartialEq, thiserror::Error)]
#[error(
    "control.adaptive_bias.max = {max} makes max * lambda = {product:.3} >= 1 (lambda = \
     {lambda:.3} 1/s, the unstable mode's largest rate); allowed: max < 1/max lambda"
)]
pub struct BiasTooLarge {
    /// b_max.
    pub max: f64,
    /// max_t λ (1/s).
    pub lambda: f64,
    /// b_max λ.
    pub product: f64,
}

/// The estimator's and the bias filter's constants. Immutable after setup.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveBiasDesign {
    /// Largest bias b_max (dimensionless, b_max λ < 1).
    pub max: f64,
    /// The w̃ the bias keeps at least (s): b = w_target − ŵ where ŵ is below it.
    pub target: f64,
    /// Adaptation gain γ of the normalized gradient (1/s).
    pub gain: f64,
    /// Time constant of the high-pass of ε and φ (s).
    pub high_pass: f64,
    /// Bandwidth ω_b of the bias filter (1/s).
    pub bandwidth: f64,
    /// Normalization ν of the gradient (units of φ², (χ/s)²).
    pub normalization: f64,
    /// The box of every estimated component (s).
    pub bounds: [f64; 2],
    /// Time constants of the momentum observer's two stages (s).
    pub observer: [f64; 2],
    /// The estimate adapts only while the reference is at rest: |z_ref′| below this (z unit/s)
    /// and y_ref′ = 0 (the residual along a moving reference would bias it).
    pub rest_tolerance: f64,
}

impl AdaptiveBiasDesign {
    /// The design of `[control.adaptive_bias]` for a law whose momentum observer has the
    /// stages `observer` (s) and whose unstable mode's rate is at most `lambda_max` (1/s).
    pub fn of(
        spec: &AdaptiveBiasSpec,
        observer: [f64; 2],
        lambda_max: f64,
    ) -> Result<Self, BiasTooLarge> {
        let product = spec.max * lambda_max;
        if product.is_nan() || product >= 1.0 {
            return Err(BiasTooLarge {
                max: spec.max,
                lambda: lambda_max,
                product,
            });
        }
        Ok(Self {
            max: spec.max,
            target: spec.target,
            gain: spec.gain,
            high_pass: spec.high_pass,
            bandwidth: spec.bandwidth,
            normalization: spec.normalization,
            bounds: [-spec.estimate_bound, spec.estimate_bound],
            observer,
            rest_tolerance: spec.rest_tolerance,
        })
    }
}

/// The estimator's state and the bias with its two rates.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveBias {
    design: AdaptiveBiasDesign,
    stage1: Vector<2>,
    stage2: Vector<2>,
    slow_phi: Vector<2>,
    slow_eps: f64,
    theta: Vector<2>,
    bias: [f64; 3],
    t_prev: Option<f64>,
    /// β of the observer's two stages and of the high-pass.
    decay: [DecayFactor; 3],
}

impl AdaptiveBias {
    /// The estimator at ŵ = 0 (the nominal plant) with b = 0.
    pub fn new(design: AdaptiveBiasDesign) -> Self {
        Self {
            design,
            stage1: Vector::<2>::zeros(),
            stage2: Vector::<2>::zeros(),
            slow_phi: Vector::<2>::zeros(),
            slow_eps: 0.0,
            theta: Vector::<2>::zeros(),
            bias: [0.0; 3],
            t_prev: None,
            decay: [design.observer[0], design.observer[1], design.high_pass].map(DecayFactor::new),
        }
    }

    /// |z_ref′| below which the reference counts as at rest.
    pub fn rest_tolerance(&self) -> f64 {
        self.design.rest_tolerance
    }

    /// The estimate ŵ (s).
    pub fn estimate(&self) -> f64 {
        self.theta[0]
    }

    /// After a gap in the samples ([`crate::ControlLaw::resume`]): the filters start over on the
    /// next sample, the estimate ŵ and the bias (b, b′, b″) are kept, so nothing is integrated
    /// across the gap and the bias goes on where it was.
    ///
    /// # Allocation
    /// None.
    pub fn resume(&mut self) {
        self.t_prev = None;
    }

    /// Feeds the regressor `phi` (κᵀδy′ and (p₀ᵀd̂) cᵀδy′) and the residual ε = n r̂ at time
    /// t; returns (b, b′, b″). A time that does not advance (a restarted plant) starts the
    /// estimator over, as [`AdaptiveBias::new`].
    ///
    /// # Allocation
    /// None.
    pub fn update(&mut self, t: f64, phi: &Vector<2>, eps: f64, adapt: bool) -> [f64; 3] {
        let d = &self.design;
        let Some(dt) = self.t_prev.filter(|&tp| t > tp).map(|tp| t - tp) else {
            // Time not advancing (a restarted plant starts again at the horizon's start): start
            // over as a fresh estimator. The first sample, or one after `resume`, keeps ŵ and
            // (b, b′, b″). Either way the filters start on this sample.
            if self.t_prev.is_some() {
                *self = Self::new(self.design);
            }
            self.t_prev = Some(t);
            self.stage1 = *phi;
            self.stage2 = *phi;
            self.slow_phi = *phi;
            self.slow_eps = eps;
            return self.bias;
        };
        self.t_prev = Some(t);
        let [b1, b2, bh] = self.decay.each_mut().map(|f| f.at(dt));
        self.stage1 += (phi - self.stage1) * b1;
        self.stage2 += (self.stage1 - self.stage2) * b2;
        self.slow_phi += (self.stage2 - self.slow_phi) * bh;
        self.slow_eps += (eps - self.slow_eps) * bh;
        let x = self.stage2 - self.slow_phi;
        let y = eps - self.slow_eps;
        let err = y - self.theta.dot(&x);
        if adapt {
            self.theta += x * (dt * d.gain * err / (d.normalization + x.norm_squared()));
        }
        self.theta = self.theta.map(|w| w.clamp(d.bounds[0], d.bounds[1]));
        let command = (d.target - self.theta[0]).clamp(0.0, d.max);
        self.bias = filter_step(self.bias, command, d.bandwidth, dt);
        self.bias
    }
}

/// One step `dt` of the bias filter b″ = ω_b² (b_cmd − b) − 2 ω_b b′ (critically damped,
/// bandwidth `w` = ω_b) towards `command`, semi-implicit Euler; returns (b, b′, b″) with b″
/// the filter's value at the new (b, b′), so that b′ is the exact rate of b over the step.
///
/// # Allocation
/// None.
fn filter_step(bias: [f64; 3], command: f64, w: f64, dt: f64) -> [f64; 3] {
    let [b, db, _] = bias;
    let ddb = w * w * (command - b) - 2.0 * w * db;
    let db = db + dt * ddb;
    let b = b + dt * db;
    [b, db, w * w * (command - b) - 2.0 * w * db]
}

/// Bounds of the bias filter's rates for every command history in [0, `max`] from rest at 0
/// (`docs/funnel-feedback.md` §3b): |b′| ≤ ω_b b_max / e and |b″| ≤ ω_b² b_max (1 + e⁻²).
/// With h(τ) = ω_b² τ e^{−ω_b τ} the filter's impulse response, b′ = ∫ h′(τ) b_cmd(t − τ) dτ
/// and b″ = ω_b² b_cmd(t) + ∫ h″(τ) b_cmd(t − τ) dτ; ∫ h′ = 0 and ∫ h″ = −ω_b², so the worst
/// command is b_max where the kernel is positive and 0 where it is negative: the positive part
/// of h′ integrates to h(1/ω_b) = ω_b/e, and b″ is extreme with b_cmd(t) = b_max and the
/// positive part of h″ (ω_b² e⁻², on τ > 2/ω_b) or with b_cmd(t) = 0 and its negative part
/// (−ω_b² (1 + e⁻²)). Returns [rate, acceleration] (1/s, 1/s²).
pub fn filter_rate_bounds(max: f64, bandwidth: f64) -> [f64; 2] {
    let e2 = (-2.0f64).exp();
    [
        bandwidth * max / std::f64::consts::E,
        bandwidth * bandwidth * max * (1.0 + e2),
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn design() -> AdaptiveBiasDesign {
        AdaptiveBiasDesign {
            max: 0.04,
            target: 0.01,
            gain: 20.0,
            high_pass: 0.1,
            bandwidth: 10.0,
            normalization: 1.0,
            bounds: [-0.1, 0.1],
            observer: [0.005, 0.01],
            rest_tolerance: 1e-4,
        }
    }

    /// ε = w φ passed through the observer's two stages, as the momentum observer returns the
    /// residual of a plant whose χ′ carries w φ; φ an oscillation of 10 rad/s.
    fn run(w: f64, adapt_until: f64) -> (AdaptiveBias, Vec<[f64; 3]>) {
        let mut est = AdaptiveBias::new(design());
        let (dt, mut lp1, mut lp2) = (1e-3, 0.0, 0.0);
        let mut out = Vec::new();
        for i in 0..3000 {
            let t = i as f64 * dt;
            let phi = Vector::<2>::new(5.0 * (10.0 * t).sin(), 0.0);
            lp1 += (w * phi[0] - lp1) * -(-dt / 0.005f64).exp_m1();
            lp2 += (lp1 - lp2) * -(-dt / 0.01f64).exp_m1();
            out.push(est.update(t, &phi, lp2, t < adapt_until));
        }
        (est, out)
    }

    #[test]
    fn the_estimate_finds_the_coefficient_and_the_bias_keeps_the_target() {
        let (est, b) = run(-0.012, 3.0);
        assert!((est.estimate() + 0.012).abs() < 1e-3, "{}", est.estimate());
        // b = target − ŵ = 0.022 within the filter's settling.
        assert!((b[2999][0] - 0.022).abs() < 1e-3, "{:?}", b[2999]);
        // A plant on the stable side: no bias.
        let (est, b) = run(0.03, 3.0);
        assert!((est.estimate() - 0.03).abs() < 1e-3, "{}", est.estimate());
        assert!(b[2999][0].abs() < 1e-6, "{:?}", b[2999]);
    }

    #[test]
    fn a_time_that_does_not_advance_starts_the_estimator_over() {
        let (mut est, b) = run(-0.012, 3.0);
        assert!(b[2999][0] > 0.02 && est.estimate() < -0.01);
        let phi = Vector::<2>::new(1.0, 0.0);
        assert_eq!(est.update(0.0, &phi, 0.0, true), [0.0; 3]);
        assert_eq!(est.estimate(), 0.0);
    }

    #[test]
    fn the_estimate_stays_in_its_box_and_the_bias_below_its_maximum() {
        let (est, b) = run(-0.5, 3.0);
        assert_eq!(est.estimate(), -0.1);
        assert!(
            b.iter().all(|b| b[0] <= 0.04 + 1e-12 && b[0] >= 0.0),
            "{:?}",
            b[2999]
        );
    }

    #[test]
    fn without_rest_the_estimate_holds_and_the_bias_rates_are_its_derivatives() {
        let (est, b) = run(-0.012, 0.0);
        assert_eq!(est.estimate(), 0.0);
        // Nominal estimate: b settles at the target.
        assert!((b[2999][0] - 0.01).abs() < 1e-6, "{:?}", b[2999]);
        // b′ is the rate of b over the step, b″ the rate of b′ over the next (semi-implicit
        // Euler: exact on the grid).
        for i in 2..300 {
            let rate = (b[i][0] - b[i - 1][0]) / 1e-3;
            assert!((rate - b[i][1]).abs() < 1e-9, "{i}: {rate} {:?}", b[i]);
            let accel = (b[i][1] - b[i - 1][1]) / 1e-3;
            assert!(
                (accel - b[i - 1][2]).abs() < 1e-7,
                "{i}: {accel} {:?}",
                b[i - 1]
            );
        }
        // The filter's rate stays below bandwidth · max / e (critically damped step).
        let peak = b.iter().map(|b| b[1].abs()).fold(0.0, f64::max);
        assert!(peak <= 10.0 * 0.01 / std::f64::consts::E * 1.02, "{peak}");
    }

    /// Runs the filter (ω_b = 10, b_max = 0.04, step `dt`) on `command(i)` for 4 s and returns
    /// the largest |b′| and |b″| and the range of b.
    fn extremes(dt: f64, command: impl Fn(usize) -> f64) -> [f64; 4] {
        let mut bias = [0.0; 3];
        let mut out = [0.0f64, 0.0, f64::INFINITY, f64::NEG_INFINITY];
        for i in 0..(4.0 / dt) as usize {
            bias = filter_step(bias, command(i), 10.0, dt);
            out[0] = out[0].max(bias[1].abs());
            out[1] = out[1].max(bias[2].abs());
            out[2] = out[2].min(bias[0]);
            out[3] = out[3].max(bias[0]);
        }
        out
    }

    #[test]
    fn the_filter_rates_stay_within_their_bounds_and_the_worst_command_reaches_them() {
        let [rate, accel] = filter_rate_bounds(0.04, 10.0);
        assert!((rate - 0.04 * 10.0 / std::f64::consts::E).abs() < 1e-15);
        for dt in [1e-3, 1e-4] {
            let n = |t: f64| (t / dt).round() as usize;
            // Adversaries in [0, b_max]: the worst command for b′ at t = 2 s (b_max on the
            // kernel's positive part, τ < 1/ω_b), the worst for b″ at t = 1.8 s (b_max on the
            // negative part of h″, τ < 2/ω_b, and 0 at t), bang-bang square waves of periods
            // 0.01 … 2 s, and pseudo-random switching every 20 ms.
            let worst_rate = extremes(dt, |i| if i >= n(1.9) && i < n(2.0) { 0.04 } else { 0.0 });
            let worst_accel = extremes(dt, |i| if i >= n(1.6) && i < n(1.8) { 0.04 } else { 0.0 });
            assert!(worst_rate[0] > 0.98 * rate, "{worst_rate:?} {rate}");
            assert!(worst_accel[1] > 0.98 * accel, "{worst_accel:?} {accel}");
            let mut all = vec![worst_rate, worst_accel];
            for period in [0.01, 0.05, 0.1, 0.2, 0.314, 0.5, 1.0, 2.0] {
                let half = n(period / 2.0).max(1);
                all.push(extremes(
                    dt,
                    |i| if (i / half) % 2 == 0 { 0.04 } else { 0.0 },
                ));
            }
            let mut state = 1u64;
            let bits: Vec<bool> = (0..n(4.0) + 1)
                .map(|i| {
                    if i % n(0.02).max(1) == 0 {
                        state = state.wrapping_mul(6364136223846793005).wrapping_add(1);
                    }
                    state >> 63 == 1
                })
                .collect();
            all.push(extremes(dt, |i| if bits[i] { 0.04 } else { 0.0 }));
            for e in &all {
                // The discrete filter overshoots the continuous bound by O(ω_b dt).
                let slack = 1.0 + 20.0 * dt;
                assert!(e[0] <= rate * slack, "dt {dt}: |b'| {} > {rate}", e[0]);
                assert!(e[1] <= accel * slack, "dt {dt}: |b''| {} > {accel}", e[1]);
                assert!(e[2] >= -1e-12 && e[3] <= 0.04 + 1e-12, "dt {dt}: b {e:?}");
            }
        }
    }
}
