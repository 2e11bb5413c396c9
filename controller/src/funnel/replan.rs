//! The reference re-planned from the measurement at a resume after a gap whose output error is
//! outside the prescribed funnel (`docs/faults.md` §2): the non-minimum-phase law then tracks
//! y_ref(t) + d(t) instead of y_ref, with d(t0) and d′(t0) the measured output error and rate,
//! d decaying to zero over a time T, and its unstable mode's reference χ_p(t) the bounded
//! solution of χ_p′ = λ χ_p + pᵀ d with χ_p(t0) the measured χ. The chains then start at zero
//! (every level inside at its own scale) instead of acting at their bandwidth on the drift the
//! gap left.
//!
//! With the frozen coefficients of the schedule at t0 (λ, p and the directions c_j; B at rest
//! after its move), in the coordinates w = A d of the new output (A = [c_jᵀ; pᵀ]) every
//! component is a quintic in τ = (t − t0)/T that ends at rest with its curvature, w_i(τ) =
//! (1 − τ)³ (w_i(0) + (T w_i′(0) + 3 w_i(0)) τ + β_i τ²): β_i = 0 for the c directions, and for
//! pᵀd the one β that makes the bounded solution χ_p(t0) = −∫ e^{−λ s} pᵀd(t0 + s) ds equal to
//! the measured χ (the undershoot a non-minimum-phase output needs to bring its unstable mode
//! back). χ_p is exact for a polynomial by parts: −Σ_k [w^{(k)}(s) − e^{−λ(T−s)} w^{(k)}(T)]/λ^{k+1}.
//! T is the shortest of a grid whose demanded output acceleration keeps ‖S⁻¹ d″‖ within
//! [`PLAN_INPUT`].

use funnelrt_shared::model::{Matrix, Vector};

/// The input (N·m or N, in the norm of u) the re-planned reference's own acceleration may ask,
/// ‖S⁻¹ d″‖ over the plan: the share of the input bound of `docs/faults.md` §2 left to the
/// plan (the chains' corrections, the feedforward and the disturbance's compensation take the
/// rest).
pub const PLAN_INPUT: f64 = 0.2;

/// The re-plan's durations tried, shortest first (s): from `PLAN_SHORTEST` by `PLAN_STEP`
/// up to `PLAN_LONGEST`.
pub const PLAN_SHORTEST: f64 = 0.25;
/// Ratio between successive durations tried.
pub const PLAN_STEP: f64 = 1.15;
/// The longest duration tried (s); a plan that needs more runs with it.
pub const PLAN_LONGEST: f64 = 4.0;

/// Points per plan at which the demanded input is checked when T is chosen.
const CHECK_POINTS: usize = 64;

/// A polynomial of degree 5 in s = t − t0 (s), monomial coefficients, lowest first.
#[derive(Clone, Copy, Debug, PartialEq)]
struct Quintic([f64; 6]);

impl Quintic {
    /// (1 − τ)³ (a + b τ + c τ²) with τ = s/T, in powers of s.
    fn ending_at_rest([a, b, c]: [f64; 3], duration: f64) -> Self {
        // (1 − τ)³ = 1 − 3τ + 3τ² − τ³.
        let cube = [1.0, -3.0, 3.0, -1.0];
        let quad = [a, b, c];
        let mut tau = [0.0; 6];
        for (i, x) in cube.iter().enumerate() {
            for (j, y) in quad.iter().enumerate() {
                tau[i + j] += x * y;
            }
        }
        let mut scale = 1.0;
        for coefficient in tau.iter_mut() {
            *coefficient *= scale;
            scale /= duration;
        }
        Self(tau)
    }

    /// The k-th derivative at s.
    fn derivative(&self, k: usize, s: f64) -> f64 {
        let mut sum = 0.0;
        for i in (k..6).rev() {
            let mut falling = 1.0;
            for j in 0..k {
                falling *= (i - j) as f64;
            }
            sum = sum * s + falling * self.0[i];
        }
        sum
    }

    fn plus(&self, other: &Self, weight: f64) -> Self {
        let mut c = self.0;
        for (a, b) in c.iter_mut().zip(other.0) {
            *a += weight * b;
        }
        Self(c)
    }

    /// The bounded solution at s of x′ = λ x + w(s) with w ≡ 0 after `end`:
    /// −∫_s^end e^{−λ(u−s)} w(u) du (s ≤ end), by parts.
    fn bounded_mode(&self, lambda: f64, s: f64, end: f64) -> f64 {
        let decay = (-lambda * (end - s)).exp();
        let mut power = 1.0 / lambda;
        let mut sum = 0.0;
        for k in 0..6 {
            sum += (self.derivative(k, s) - decay * self.derivative(k, end)) * power;
            power /= lambda;
        }
        -sum
    }
}

/// What the law measured at the resume that the plan starts from, with the schedule's frozen
/// coefficients there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanStart<const M: usize> {
    /// Resume time t0 (s).
    pub t0: f64,
    /// δy(t0), δy′(t0) against the reference (m, m/s).
    pub error: [Vector<M>; 2],
    /// The measured χ(t0) against the reference.
    pub chi: f64,
    /// λ(t0) (1/s, > 0).
    pub lambda: f64,
    /// A = [c_jᵀ; pᵀ] at t0.
    pub outputs: Matrix<M, M>,
    /// S⁻¹ at t0: the input per output acceleration.
    pub inverse_gain: Matrix<M, M>,
}

/// The re-planned reference offset d(t) and the unstable mode's reference χ_p(t) that goes
/// with it; zero after t0 + T. Plain data, `Copy`: it lives in the law's state.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Replan<const M: usize> {
    /// Resume time t0 (s).
    pub t0: f64,
    /// Duration T (s).
    pub duration: f64,
    /// The largest ‖S⁻¹ d″‖ over the plan (at t0's S).
    pub demanded_input: f64,
    lambda: f64,
    /// w = A d, per component.
    outputs: [Quintic; M],
    inverse_outputs: Matrix<M, M>,
}

/// d, d′, d″ and χ_p, χ_p′, χ_p″ of a plan at one time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PlanAt<const M: usize> {
    /// d, d′, d″ (m, m/s, m/s²).
    pub offset: [Vector<M>; 3],
    /// χ_p, χ_p′, χ_p″.
    pub chi: [f64; 3],
}

impl<const M: usize> Replan<M> {
    /// The plan from `start`: the shortest duration on the grid whose demanded input stays
    /// within [`PLAN_INPUT`]. `None` where A is singular or λ ≤ 0 (no unstable mode to plan).
    ///
    /// # Allocation
    /// None (a bounded search: at most ~20 durations of [`CHECK_POINTS`] points, at a resume
    /// only).
    pub fn choose(start: &PlanStart<M>) -> Option<Self> {
        if start.lambda <= 0.0 || !start.lambda.is_finite() {
            return None;
        }
        let inverse_outputs = start.outputs.try_inverse()?;
        let mut duration = PLAN_SHORTEST;
        loop {
            let plan = Self::with_duration(start, inverse_outputs, duration);
            if plan.demanded_input <= PLAN_INPUT || duration * PLAN_STEP > PLAN_LONGEST {
                return plan.demanded_input.is_finite().then_some(plan);
            }
            duration *= PLAN_STEP;
        }
    }

    /// The plan from `start` that stays inside `envelope`: the shortest duration on the grid
    /// whose demanded input stays within `input` and whose offset keeps ‖d(t0 + s)‖ ≤
    /// `envelope(s)` at every check point ([`Self::envelope_share`] ≤ 1), the planned start of
    /// `docs/funnel-feedback.md` §5d (the plan's share of the prescribed funnel). `None` where
    /// no duration on the grid does both, A is singular or λ ≤ 0.
    ///
    /// # Allocation
    /// None (as [`Self::choose`]).
    pub fn choose_within(
        start: &PlanStart<M>,
        input: f64,
        envelope: impl Fn(f64) -> f64,
    ) -> Option<Self> {
        Self::choose_within_where(start, input, envelope, |_| true)
    }

    /// [`Self::choose_within`] with one more condition on the plan, `accept` (the planned
    /// start's authority condition of `docs/funnel-feedback.md` §5d: the plan's own drift on
    /// the top levels, [`Self::level_drift`], within the share of the chains' authority left
    /// to it): the shortest duration on the grid that meets all three.
    ///
    /// # Allocation
    /// None (as [`Self::choose`]).
    pub fn choose_within_where(
        start: &PlanStart<M>,
        input: f64,
        envelope: impl Fn(f64) -> f64,
        accept: impl Fn(&Self) -> bool,
    ) -> Option<Self> {
        if start.lambda <= 0.0 || !start.lambda.is_finite() {
            return None;
        }
        let inverse_outputs = start.outputs.try_inverse()?;
        let mut duration = PLAN_SHORTEST;
        while duration <= PLAN_LONGEST {
            let plan = Self::with_duration(start, inverse_outputs, duration);
            if plan.demanded_input <= input
                && plan.envelope_share(&envelope) <= 1.0
                && accept(&plan)
            {
                return Some(plan);
            }
            duration *= PLAN_STEP;
        }
        None
    }

    /// The largest drift the plan's own acceleration puts on the top levels, max over the
    /// check points s and the outputs i of |w_i″(s)| · `scale(i, s)`, where w = A d (the c
    /// directions, then pᵀd) and `scale(i, s)` turns output i's acceleration at t0 + s into
    /// the units of its top level's rate per unit of the gain in force (`docs/funnel-feedback.md`
    /// §5d, the authority condition). To keep the chains' outputs (δy − d, χ − χ_p) at rest the
    /// input must produce the output acceleration d″; the chains' top levels see A d″ as a drift
    /// (the χ row through χ‴'s δy″ coefficient p, the c rows through c_jᵀδy″). NaN for a
    /// non-finite plan.
    ///
    /// # Allocation
    /// None.
    pub fn level_drift(&self, scale: impl Fn(usize, f64) -> f64) -> f64 {
        let mut worst = 0.0f64;
        for i in 0..=CHECK_POINTS {
            let s = self.duration * i as f64 / CHECK_POINTS as f64;
            let w2 = self.w(2, s);
            for (j, a) in w2.iter().enumerate() {
                let drift = a.abs() * scale(j, s);
                if !drift.is_finite() {
                    return f64::NAN;
                }
                worst = worst.max(drift);
            }
        }
        worst
    }

    /// The largest ‖d(t0 + s)‖ / `envelope(s)` over the plan's check points and its end (NaN
    /// for a non-finite offset).
    ///
    /// # Allocation
    /// None.
    pub fn envelope_share(&self, envelope: impl Fn(f64) -> f64) -> f64 {
        let mut worst = 0.0f64;
        for i in 0..=CHECK_POINTS {
            let s = self.duration * i as f64 / CHECK_POINTS as f64;
            let share = (self.inverse_outputs * self.w(0, s)).norm() / envelope(s);
            if !share.is_finite() {
                return f64::NAN;
            }
            worst = worst.max(share);
        }
        worst
    }

    fn with_duration(start: &PlanStart<M>, inverse_outputs: Matrix<M, M>, duration: f64) -> Self {
        let [w0, w1] = start.error.map(|e| start.outputs * e);
        let outputs: [Quintic; M] = std::array::from_fn(|i| {
            let base =
                Quintic::ending_at_rest([w0[i], duration * w1[i] + 3.0 * w0[i], 0.0], duration);
            if i + 1 < M {
                return base;
            }
            // The one free coefficient of pᵀd puts χ_p(t0) on the measured χ.
            let bump = Quintic::ending_at_rest([0.0, 0.0, 1.0], duration);
            let per_unit = bump.bounded_mode(start.lambda, 0.0, duration);
            let missing = start.chi - base.bounded_mode(start.lambda, 0.0, duration);
            base.plus(&bump, missing / per_unit)
        });
        let mut plan = Self {
            t0: start.t0,
            duration,
            demanded_input: 0.0,
            lambda: start.lambda,
            outputs,
            inverse_outputs,
        };
        for i in 0..=CHECK_POINTS {
            let s = duration * i as f64 / CHECK_POINTS as f64;
            let d2 = plan.inverse_outputs * plan.w(2, s);
            plan.demanded_input = plan.demanded_input.max((start.inverse_gain * d2).norm());
        }
        plan
    }

    fn w(&self, k: usize, s: f64) -> Vector<M> {
        Vector::<M>::from_fn(|i, _| self.outputs[i].derivative(k, s))
    }

    /// Whether the plan still offsets the reference at `t` (t0 ≤ t < t0 + T).
    #[inline]
    pub fn active(&self, t: f64) -> bool {
        t >= self.t0 && t < self.t0 + self.duration
    }

    /// d and χ_p with two rates at `t` (zero outside the plan).
    ///
    /// # Allocation
    /// None.
    pub fn at(&self, t: f64) -> PlanAt<M> {
        if !self.active(t) {
            return PlanAt {
                offset: [Vector::<M>::zeros(); 3],
                chi: [0.0; 3],
            };
        }
        let s = t - self.t0;
        let offset = [0, 1, 2].map(|k| self.inverse_outputs * self.w(k, s));
        let mode = &self.outputs[M - 1];
        let x0 = mode.bounded_mode(self.lambda, s, self.duration);
        let x1 = self.lambda * x0 + mode.derivative(0, s);
        let x2 = self.lambda * x1 + mode.derivative(1, s);
        PlanAt {
            offset,
            chi: [x0, x1, x2],
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start() -> PlanStart<2> {
        PlanStart {
            t0: 4.0,
            error: [Vector::<2>::new(6e-3, -2e-3), Vector::<2>::new(0.02, 0.01)],
            chi: 3e-4,
            lambda: 11.7,
            outputs: Matrix::<2, 2>::new(0.8, 0.6, -0.3, 0.9),
            inverse_gain: Matrix::<2, 2>::new(0.5, 0.1, 0.1, 0.4),
        }
    }

    /// The plan starts on the measurement (d, d′ and χ_p at t0), χ_p solves its mode's
    /// equation (finite differences), and everything ends at rest at t0 + T.
    #[test]
    fn the_plan_starts_on_the_measurement_and_ends_at_rest() {
        let s = start();
        let plan = Replan::choose(&s).expect("a plan");
        assert!(plan.demanded_input <= PLAN_INPUT, "{plan:?}");
        let at0 = plan.at(s.t0);
        assert!((at0.offset[0] - s.error[0]).norm() < 1e-12);
        assert!((at0.offset[1] - s.error[1]).norm() < 1e-12);
        assert!(
            (at0.chi[0] - s.chi).abs() < 1e-9 * s.chi.abs().max(1e-6),
            "{at0:?}"
        );
        let h = 1e-6;
        for i in 1..20 {
            let t = s.t0 + plan.duration * i as f64 / 20.0;
            let (a, b) = (plan.at(t - h), plan.at(t + h));
            let rate = (b.chi[0] - a.chi[0]) / (2.0 * h);
            let here = plan.at(t);
            let p_d = (s.outputs * here.offset[0])[1];
            assert!(
                (rate - (s.lambda * here.chi[0] + p_d)).abs() < 1e-6,
                "t = {t}"
            );
            assert!((here.chi[1] - rate).abs() < 1e-6);
            let accel = (b.offset[1] - a.offset[1]) / (2.0 * h);
            assert!((accel - here.offset[2]).norm() < 1e-5);
        }
        let end = plan.at(s.t0 + plan.duration * (1.0 - 1e-9));
        assert!(end.offset.iter().all(|x| x.norm() < 1e-6), "{end:?}");
        assert!(end.chi[0].abs() < 1e-9, "{end:?}");
        assert_eq!(plan.at(s.t0 + plan.duration + 0.1).chi, [0.0; 3]);
    }

    /// A plan inside an envelope keeps ‖d‖ within it at 1000 times (not only the check points),
    /// starts on the measurement like the resume's, and an envelope below ‖d(t0)‖ has no plan.
    #[test]
    fn a_plan_within_an_envelope_stays_inside_it_or_is_refused() {
        let s = start();
        let d0 = s.error[0].norm();
        let envelope = |t: f64| 2.0 * d0 * (-2.0 * t).exp();
        let plan = Replan::choose_within(&s, PLAN_INPUT, envelope).expect("a plan inside");
        assert!(plan.envelope_share(envelope) <= 1.0 && plan.demanded_input <= PLAN_INPUT);
        assert!((plan.at(s.t0).offset[0] - s.error[0]).norm() < 1e-12);
        for i in 0..1000 {
            let t = plan.duration * i as f64 / 1000.0;
            let d = plan.at(s.t0 + t).offset[0].norm();
            assert!(d <= 1.01 * envelope(t), "t = {t}: {d} vs {}", envelope(t));
        }
        assert!(Replan::choose_within(&s, PLAN_INPUT, |_| 0.9 * d0).is_none());
    }

    /// The plan's drift on the top levels is A d″ (the acceleration of w = A d) read at the
    /// check points: the same as A times the offset's acceleration of [`Replan::at`] (central
    /// differences of d′ there), and a plan asked for less drift is longer and asks less.
    #[test]
    fn the_plans_drift_is_its_output_acceleration_and_a_bound_on_it_lengthens_the_plan() {
        let s = start();
        let d0 = s.error[0].norm();
        let envelope = |t: f64| 2.0 * d0 * (-0.5 * t).exp();
        let plan = Replan::choose_within(&s, 10.0, envelope).expect("a plan inside");
        let scale = [1.0, 0.5];
        let drift = plan.level_drift(|i, _| scale[i]);
        let h = 1e-6;
        let mut seen = 0.0f64;
        for i in 0..CHECK_POINTS {
            // d″ by differences of d′ (forward at t0, where the plan starts); at t0 + T the
            // quintics end with zero curvature.
            let t = s.t0 + plan.duration * i as f64 / CHECK_POINTS as f64;
            let accel = if i == 0 {
                (plan.at(t + h).offset[1] - plan.at(t).offset[1]) / h
            } else {
                (plan.at(t + h).offset[1] - plan.at(t - h).offset[1]) / (2.0 * h)
            };
            let w2 = s.outputs * accel;
            seen = seen
                .max((w2[0] * scale[0]).abs())
                .max((w2[1] * scale[1]).abs());
        }
        assert!(
            (drift - seen).abs() <= 1e-4 * drift,
            "{drift} vs {seen} (finite differences)"
        );
        let gentler = Replan::choose_within_where(&s, 10.0, envelope, |p| {
            p.level_drift(|i, _| scale[i]) <= 0.5 * drift
        })
        .expect("a longer plan");
        assert!(gentler.duration > plan.duration, "{gentler:?} vs {plan:?}");
        assert!(gentler.level_drift(|i, _| scale[i]) <= 0.5 * drift);
        assert!(
            Replan::choose_within_where(&s, 10.0, envelope, |_| false).is_none(),
            "a plan refused by the condition"
        );
    }

    /// The undershoot bound of §5d (`PlannedStart::undershoot_need`): a plan inside the envelope
    /// E e^{−c s} starts its unstable mode at most at |p| E/(λ + c); every plan found for a
    /// growing measured χ obeys it (need ≤ 1, up to the check points), the plans stop before
    /// it, and a χ beyond it has no plan.
    #[test]
    fn no_plan_inside_an_envelope_starts_beyond_the_undershoot_bound() {
        use crate::funnel::start::PlannedStart;
        let (e, c) = (8e-3, 3.0);
        let envelope = |t: f64| e * (-c * t).exp();
        let p_norm = start().outputs.row(1).norm();
        let mut planned = 0;
        for k in 1..=40 {
            let mut s = start();
            s.error[1] = Vector::<2>::zeros();
            s.chi = 1.5e-5 * k as f64;
            let need = PlannedStart::undershoot_need(s.chi, s.lambda, p_norm, e, c);
            let Some(plan) = Replan::choose_within(&s, 10.0, envelope) else {
                continue;
            };
            planned += 1;
            assert!((plan.at(s.t0).chi[0] - s.chi).abs() < 1e-9);
            assert!(
                need <= 1.0,
                "chi {}: planned beyond the bound, {need}",
                s.chi
            );
        }
        assert!(planned >= 10, "only {planned} of 40 planned");
        let mut beyond = start();
        beyond.error[1] = Vector::<2>::zeros();
        beyond.chi = 1.01 * p_norm * e / (beyond.lambda + c);
        assert!(Replan::choose_within(&beyond, 10.0, envelope).is_none());
    }

    /// A larger error needs a longer plan for the same input.
    #[test]
    fn a_larger_error_is_planned_over_a_longer_time() {
        let small = Replan::choose(&start()).unwrap();
        let mut s = start();
        s.error = s.error.map(|e| e * 5.0);
        s.chi *= 5.0;
        let large = Replan::choose(&s).unwrap();
        assert!(large.duration > small.duration, "{small:?} {large:?}");
    }
}
