//! Level funnels that start wide enough for the initial state (`docs/funnel-feedback.md` §5c):
//! hypothesis (I) of the theorem, checked and made true at the first sample.
//!
//! The chains' funnels are constant multiples of one radius ρ_y (the output's funnel). A start
//! inside ρ_y does not put the levels inside theirs: the sizing (5.1) gives each new output a
//! share of ρ_y, and the upper levels carry α(e²) e of the lower ones. The law therefore runs
//! its chains on the radius
//!
//! ```text
//! ρ̃(t) = ρ_y(t) + w0 e^{−c (t − t0)},   c = sup_t (−ρ_y′/ρ_y) = (ε0 − ε∞)/(τ ε0),
//! ```
//!
//! with w0 = 0 when every level of the first sample t0 is already inside its lemma bound
//! ([`LEMMA_SHARE`]: hypothesis (I) holds on the prescribed funnels, and the chains certify ρ_y
//! itself), else w0 > 0 the smallest value (on a geometric grid) that puts every level inside
//! its lemma bound with the margin [`START_MARGIN`]. Because the extra
//! term decays at the rate c, −ρ̃′/ρ̃ is a mediant of −ρ_y′/ρ_y ≤ c and c, so it never exceeds c:
//! μ̄ and with it the lemma's bounds ē0, ē1, Q̄ and the sizing are those of ρ_y, unchanged.
//! The chains then certify ‖δy‖ < F ρ̃(t) + residual, wider than ρ_y by F w0 e^{−c(t−t0)}
//! while the extra term lasts, which is why only w0 = 0 counts as (I) in the run certificate.
//!
//! The same choice is made again at the first sample after a gap in the measurements (a paused
//! plant or controller, a lost link: [`crate::ControlLaw::resume`]) or after a restart, with t0
//! that sample's time. Where the output error itself is on or outside the funnel of y there
//! (‖δy‖ ≥ ρ_y(t0)), the widening also puts ‖δy‖ at most at [`REOPENED_LEVEL`] of ρ̃(t0), and
//! the funnel of y is **re-opened** to ρ̃ — funnel control's own answer to an error outside the
//! funnel — until ρ̃ − ρ_y is below [`REOPENED_END`] of ρ_y; the law reports that radius in its
//! tracking, so the recordings show the interval in which the prescribed funnel was suspended
//! (`docs/faults.md` §2).

use super::certificate::funnel_growth_rate;
use funnelrt_shared::funnel::ExponentialFunnel;

/// Each level must start inside this share of its bound (ē0, ē1, Q̄, ē_top): the chains then
/// start where α(e²) ≈ 1, so a widened start is corrected by the linear chain (at 0.9 the
/// lower levels' α of up to 1.6 made the non-minimum-phase undershoot of a 10 mm start on
/// B-mismatch 13.6 mm instead of 13.0 mm, `docs/funnel-feedback.md` §5c).
pub const START_MARGIN: f64 = 0.3;

/// At the first sample the unwidened funnels are kept whenever every level is within this share
/// of its lemma bound (ē0, ē1, Q̄, ē_top): that is hypothesis (I) of the theorem itself, so the
/// chains then certify the prescribed funnel, ‖δy‖ < F ρ_y (`docs/funnel-feedback.md` §5c).
/// Only a start outside it is widened, to [`START_MARGIN`].
pub const LEMMA_SHARE: f64 = 1.0;

/// Ratio between successive widening factors tried at the first sample (the grid of w0).
pub const WIDENING_STEP: f64 = 1.05;

/// Largest widening factor ρ̃(t0)/ρ_y(t0) tried; a start that needs more is reported as not
/// satisfying (I) and runs with this widening.
pub const WIDENING_LIMIT: f64 = 1.0e4;

/// Where the output error is outside the funnel of y at t0, the widened radius puts it at
/// most at this share of ρ̃(t0): the middle of the re-opened funnel, where α is still mild
/// (α(0.25) = 4/3).
pub const REOPENED_LEVEL: f64 = 0.5;

/// A re-opened funnel of y counts as closed back onto the prescribed one once ρ̃ − ρ_y is below
/// this share of ρ_y: the law then reports ρ_y again (a jump of at most that share).
pub const REOPENED_END: f64 = 1e-3;

/// The law's shares F′ of the prescribed funnel tried, largest first, for a start planned from
/// the measurement (`docs/funnel-feedback.md` §5d): the chains run on ρ̃ = ρ_y − (1 − F′) ρ_y(t0)
/// e^{−c (t − t0)} and the plan keeps ‖d‖ within the rest, so that ‖δy‖ ≤ ‖d‖ + ‖δy − d‖ stays
/// inside ρ_y itself. A small share is no longer cut off by a floor (0.3 before): the plan's
/// drift on the top levels must fit [`PLAN_DRIFT_SHARE`] of the chains' authority on ρ̃ (the
/// law's check), and the run certificate adds the model's drift rescaled onto ρ̃ (the authority
/// claim (A)). Not below 0.1: there the growth of ρ̃ back to ρ_y (`PlannedStart::growth_share`,
/// 0.18 of c at 0.1 on B) and the rate the drift asks (the lowest admissible rate / F′) leave
/// little, and no start measured needed less.
pub const PLAN_SPLITS: [f64; 9] = [0.8, 0.7, 0.6, 0.5, 0.4, 0.3, 0.2, 0.15, 0.1];

/// The share of the top levels' authority at their linear point, Â(e*) relative to the gain,
/// that a planned start's own acceleration may take as a drift (`PlannedStart::top_drift`,
/// [`super::replan::Replan::level_drift`] on ρ̃ relative to the full gain k): the law
/// does not know the true plant, so it leaves the other half to the model error, the coupling
/// and the sampling, which the run certificate's authority claim adds (the box of the sampled
/// top levels, `docs/funnel-feedback.md` §10 T3, with (H3)'s drift rescaled onto ρ̃ plus this
/// one, within e*).
pub const PLAN_DRIFT_SHARE: f64 = 0.5;

/// The share of the plan's part (1 − F′) ρ_y(t0) e^{−c (t − t0)} of the funnel that its offset
/// ‖d‖ may fill at the plan's check points: the margin covers ‖d‖ between them (a quintic of
/// bounded rate) and keeps the error strictly inside.
pub const PLAN_FILL: f64 = 0.9;

/// What a planned start decided (`docs/funnel-feedback.md` §5d): the law's share F′ of the
/// prescribed funnel and the plan's feasibility, the conditions the run certificate checks.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct PlannedStart {
    /// F′ ∈ (0, 1): ρ̃(t0) = F′ ρ_y(t0).
    pub split: f64,
    /// The plan's duration T (s).
    pub duration: f64,
    /// The largest ‖d(t)‖ / ((1 − F′) ρ_y(t0) e^{−c (t − t0)}) at the plan's check points
    /// (≤ [`PLAN_FILL`] for a feasible plan).
    pub envelope_share: f64,
    /// The largest ‖S⁻¹ d″‖ over the plan (N·m or N): reported, not bounded — what the plan's
    /// acceleration does to the chains is bounded by the authority condition (`top_drift`),
    /// which replaced the earlier fixed input share 0.5 (`docs/funnel-feedback.md` §5d claim 4).
    pub demanded_input: f64,
    /// sup ρ̃′/ρ̃ / c ([`Self::growth_share`]): the lemma of §5a holds for |μ| ≤ μ̄, so the
    /// law's radius may grow back towards ρ_y at most at the rate c (≤ 1 for a feasible split).
    pub growth_share: f64,
    /// The plan's own drift on the top levels on ρ̃ relative to the gain (the units of the
    /// sampled box's drift, (H3)'s drift / k): max over the plan's check points and outputs of
    /// |(A d″)_i| ϕ̃_i/ω^{r_i+1} / k, ϕ̃_i = 1/(β_i ρ̃) and r_i the relative degree of output i
    /// (a planned start runs the full gain k; ≤ [`PLAN_DRIFT_SHARE`] Â(e*) for a feasible plan).
    pub top_drift: f64,
}

impl PlannedStart {
    /// The radius the plan's offset may fill `s` ≥ 0 after t0, (1 − F′) ρ_y(t0) e^{−c s}
    /// = ρ_y(t0 + s) − ρ̃(t0 + s): the part of the prescribed funnel the law's chains leave to it.
    ///
    /// # Allocation
    /// None.
    pub fn envelope(funnel: &ExponentialFunnel, t0: f64, split: f64, s: f64) -> f64 {
        (1.0 - split) * funnel.radius(t0) * (-funnel_growth_rate(funnel) * s.max(0.0)).exp()
    }

    /// The necessary condition of a plan's undershoot (`docs/funnel-feedback.md` §5d): a plan
    /// with ‖d(t0 + s)‖ ≤ E e^{−c s} for all s ≥ 0 has |pᵀd| ≤ |p| E e^{−c s}, so its unstable
    /// mode's bounded solution χ_p(t0) = −∫ e^{−λ s} pᵀd(t0 + s) ds is at most |p| E/(λ + c) in
    /// magnitude. Returns |χ(t0)| (λ + c)/(|p| E): above 1, no plan of any shape inside the
    /// envelope E e^{−c s} can start on the measured χ (`p_norm` = |p|, `envelope` = E).
    ///
    /// # Allocation
    /// None.
    pub fn undershoot_need(chi: f64, lambda: f64, p_norm: f64, envelope: f64, c: f64) -> f64 {
        chi.abs() * (lambda + c) / (p_norm * envelope)
    }

    /// sup_t ρ̃′/ρ̃ / c for the law's radius ρ̃ = ρ_y − (1 − F′) ρ_y(t0) e^{−c (t − t0)} of the
    /// share `split` = F′, on a grid of [`GROWTH_POINTS`] times over 20 time constants
    /// (ρ̃′ = ρ_y′ + c w e^{−c s} in closed form; after that the excess is below e^{−20·c·τ_max}
    /// of its start). Where ρ̃ grows (ρ̃′ > 0) the level funnels widen, μ < 0 in the lemma of
    /// §5a, whose conditions C0–C2 bound |μ| by μ̄ = c/ω; a share ≤ 1 keeps them.
    ///
    /// # Allocation
    /// None.
    pub fn growth_share(funnel: &ExponentialFunnel, t0: f64, split: f64) -> f64 {
        let c = funnel_growth_rate(funnel);
        let span = 20.0 * funnel.tau.max(1.0 / c);
        let mut worst = f64::NEG_INFINITY;
        for i in 0..=GROWTH_POINTS {
            let s = span * i as f64 / GROWTH_POINTS as f64;
            let decay = (funnel.eps0 - funnel.eps_inf) * (-(t0 + s) / funnel.tau).exp();
            let extra = Self::envelope(funnel, t0, split, s);
            let rate = (-decay / funnel.tau + c * extra) / (funnel.radius(t0 + s) - extra);
            worst = worst.max(rate / c);
        }
        worst
    }
}

/// Grid points of [`PlannedStart::growth_share`].
pub const GROWTH_POINTS: usize = 4000;

/// What the first sample decided: the widening of the level funnels and whether (I) holds.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct StartWidening {
    /// First sample time t0 (s).
    pub t0: f64,
    /// ρ̃(t0)/ρ_y(t0) ≥ 1 (1: the start fits the unwidened funnels).
    pub factor: f64,
    /// w0 = (factor − 1) ρ_y(t0) (m-scaled like ρ_y).
    pub extra: f64,
    /// Decay rate c of the extra term (1/s).
    pub decay: f64,
    /// Whether the criterion the law chose by holds with this widening: at the first sample
    /// every level inside its lemma bound unwidened ([`LEMMA_SHARE`], hypothesis (I) on the
    /// prescribed funnels) or inside START_MARGIN of it with the widening; after a gap the
    /// error and every level at most at REOPENED_LEVEL of their funnels (the law scales that
    /// share onto START_MARGIN).
    pub holds: bool,
    /// The largest share of the chosen criterion after the widening (see [`Self::holds`]).
    pub worst_share: f64,
    /// Whether the output error was on or outside the funnel of y at t0, so that the funnel of
    /// y is re-opened to ρ̃ (the prescribed funnel suspended) while the widening lasts.
    pub reopened: bool,
    /// Whether it was chosen at the first sample after a gap (the law's resume) rather than at
    /// the start: the law's gain then follows ρ̃ (`docs/faults.md` §2).
    pub after_gap: bool,
    /// A start planned from the measurement (`docs/funnel-feedback.md` §5d): the chains run on
    /// the share `factor` = F′ < 1 of the prescribed funnel and track y_ref + d(t).
    pub plan: Option<PlannedStart>,
}

impl StartWidening {
    /// The smallest factor G on the grid 1, 1.05, 1.05², … (up to [`WIDENING_LIMIT`]) with
    /// `share(G ρ_y(t0)) ≤ START_MARGIN`, where `share(ρ̃)` is the largest |e_k|/bound_k of the
    /// sample's levels on the radius ρ̃; where the output error `error` = ‖δy(t0)‖ is on or
    /// outside ρ_y(t0), also `error ≤ REOPENED_LEVEL G ρ_y(t0)` (the funnel of y re-opened).
    ///
    /// # Allocation
    /// None (a bounded loop of at most ~190 evaluations, at the first sample after a start,
    /// a gap or a restart only).
    pub fn choose(
        funnel: &ExponentialFunnel,
        t0: f64,
        error: f64,
        mut share: impl FnMut(f64) -> f64,
    ) -> Self {
        let rho = funnel.radius(t0);
        let reopened = error >= rho;
        let mut share = |r: f64| {
            let levels = share(r);
            if reopened {
                levels.max(START_MARGIN * error / (REOPENED_LEVEL * r))
            } else {
                levels
            }
        };
        let fits = |worst: f64| worst <= START_MARGIN; // false for NaN
        let mut factor = 1.0;
        let mut worst = share(rho);
        while !fits(worst) && factor < WIDENING_LIMIT {
            factor *= WIDENING_STEP;
            worst = share(factor * rho);
        }
        Self::decided(funnel, t0, factor, fits(worst), worst, reopened)
    }

    /// The widening `factor` chosen at `t0` with its verdict (not after a gap).
    fn decided(
        funnel: &ExponentialFunnel,
        t0: f64,
        factor: f64,
        holds: bool,
        worst_share: f64,
        reopened: bool,
    ) -> Self {
        Self {
            t0,
            factor,
            extra: (factor - 1.0) * funnel.radius(t0),
            decay: funnel_growth_rate(funnel),
            holds,
            worst_share,
            reopened,
            after_gap: false,
            plan: None,
        }
    }

    /// The start planned from the measurement at `t0` (`docs/funnel-feedback.md` §5d): the
    /// chains on ρ̃ = ρ_y − (1 − F′) ρ_y(t0) e^{−c (t − t0)} (factor F′ < 1, `extra` < 0), which
    /// shrinks at a rate of at most c like ρ_y (so the lemma's bounds and the sizing are those
    /// of ρ_y) and stays at least F′ ρ_y; `share` is the largest level share of the first sample
    /// against the planned reference on ρ̃(t0), and (I) holds when it is within [`LEMMA_SHARE`].
    pub fn planned(funnel: &ExponentialFunnel, t0: f64, plan: PlannedStart, share: f64) -> Self {
        let mut start = Self::decided(funnel, t0, plan.split, share <= LEMMA_SHARE, share, false);
        start.plan = Some(plan);
        start
    }

    /// The choice at the first sample after a start: no widening (G = 1) when the output error is
    /// inside ρ_y(t0) and `share(ρ_y(t0)) ≤ LEMMA_SHARE` (hypothesis (I) holds on the prescribed
    /// funnels), else [`Self::choose`].
    ///
    /// # Allocation
    /// None (as [`Self::choose`]).
    pub fn choose_first(
        funnel: &ExponentialFunnel,
        t0: f64,
        error: f64,
        mut share: impl FnMut(f64) -> f64,
    ) -> Self {
        let rho = funnel.radius(t0);
        let unwidened = share(rho);
        if error < rho && unwidened <= LEMMA_SHARE {
            Self::decided(funnel, t0, 1.0, true, unwidened, false)
        } else {
            Self::choose(funnel, t0, error, share)
        }
    }

    /// The radius of y's funnel in force at the prescribed radius `prescribed` and the widened
    /// radius `widened` (= [`Self::radius`]) of the same time: the widened one while a re-opened
    /// funnel lasts (more than [`REOPENED_END`] above the prescribed), else the prescribed one.
    ///
    /// # Allocation
    /// None.
    #[inline]
    pub fn output_radius(&self, prescribed: f64, widened: f64) -> f64 {
        if self.reopened && widened - prescribed >= REOPENED_END * prescribed {
            widened
        } else {
            prescribed
        }
    }

    /// ρ̃(t) = ρ_y(t) + w0 e^{−c (t − t0)}: the radius the chains' funnels are multiples of.
    ///
    /// # Allocation
    /// None.
    #[inline]
    pub fn radius(&self, funnel: &ExponentialFunnel, t: f64) -> f64 {
        let rho = funnel.radius(t);
        if self.extra == 0.0 {
            rho
        } else {
            rho + self.extra * (-self.decay * (t - self.t0).max(0.0)).exp()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn funnel() -> ExponentialFunnel {
        ExponentialFunnel {
            eps0: 0.02,
            eps_inf: 0.002,
            tau: 0.2,
        }
    }

    #[test]
    fn the_widened_radius_decays_no_faster_than_the_funnel_allows() {
        let f = funnel();
        let start = StartWidening::choose(&f, 0.0, 0.0, |rho| 0.05 / rho);
        assert!(start.holds && start.factor > 2.0, "{start:?}");
        let c = funnel_growth_rate(&f);
        let h = 1e-6;
        for i in 0..3000 {
            let t = i as f64 * 1e-3 + h;
            let r = start.radius(&f, t);
            let rate = -(start.radius(&f, t + h) - start.radius(&f, t - h)) / (2.0 * h) / r;
            assert!(rate <= c * (1.0 + 1e-6), "t = {t}: {rate} > {c}");
            assert!(r >= f.radius(t));
        }
    }

    /// An error of 6 mm against a 2 mm funnel (a resume after a gap): the funnel of y is
    /// re-opened so that the error sits at REOPENED_LEVEL of it, reported until its excess has
    /// decayed below REOPENED_END; an error inside keeps the prescribed funnel of y.
    #[test]
    fn an_error_outside_reopens_the_funnel_of_y_until_the_widening_has_decayed() {
        let f = funnel();
        let t0 = 4.0;
        let rho = f.radius(t0);
        let error = 3.0 * rho;
        let start = StartWidening::choose(&f, t0, error, |_| 0.0);
        assert!(start.reopened && start.holds, "{start:?}");
        let widened = start.radius(&f, t0);
        assert!(error <= REOPENED_LEVEL * widened, "{error} vs {widened}");
        assert!(
            error > REOPENED_LEVEL * widened / WIDENING_STEP,
            "not the smallest widening"
        );
        assert_eq!(start.output_radius(rho, widened), widened);
        let end = t0 + ((start.extra / (REOPENED_END * rho)).ln()) / start.decay;
        let later = |t: f64| start.output_radius(f.radius(t), start.radius(&f, t));
        assert!(later(end - 0.05) > f.radius(end - 0.05));
        assert_eq!(later(end + 0.05), f.radius(end + 0.05));
        let inside = StartWidening::choose(&f, t0, 0.5 * rho, |r| 0.6 * rho / r);
        assert!(!inside.reopened && inside.factor > 1.0, "{inside:?}");
        assert_eq!(inside.output_radius(rho, inside.radius(&f, t0)), rho);
    }

    /// A first sample whose levels are inside their lemma bounds but above START_MARGIN keeps
    /// the prescribed funnels ((I) holds there); one just outside them is widened to
    /// START_MARGIN, and an error outside ρ_y is widened whatever the levels say.
    #[test]
    fn a_first_sample_inside_the_lemma_bounds_is_not_widened() {
        let f = funnel();
        let rho = f.radius(0.0);
        let inside = StartWidening::choose_first(&f, 0.0, 0.5 * rho, |r| 0.99 * rho / r);
        assert_eq!(
            (inside.factor, inside.extra, inside.holds),
            (1.0, 0.0, true)
        );
        assert!((inside.worst_share - 0.99).abs() < 1e-12, "{inside:?}");
        let outside = StartWidening::choose_first(&f, 0.0, 0.5 * rho, |r| 1.01 * rho / r);
        assert!(
            outside.holds && outside.factor > 1.01 / START_MARGIN,
            "{outside:?}"
        );
        assert!(outside.worst_share <= START_MARGIN, "{outside:?}");
        let beyond = StartWidening::choose_first(&f, 0.0, 1.2 * rho, |_| 0.0);
        assert!(beyond.reopened && beyond.factor > 1.0, "{beyond:?}");
        let never = StartWidening::choose_first(&f, 0.0, 0.0, |_| f64::NAN);
        assert!(!never.holds, "{never:?}");
    }

    /// The planned start's radius ρ̃ = ρ_y − (1 − F′) ρ_y(t0) e^{−c (t − t0)} (§5d): at least
    /// F′ ρ_y, shrinking at most at c and growing at most at the rate `growth_share` reports
    /// (central differences), the plan's envelope ρ_y − ρ̃ exactly.
    #[test]
    fn the_planned_radius_stays_above_its_share_and_changes_no_faster_than_reported() {
        let f = funnel();
        let c = funnel_growth_rate(&f);
        for split in PLAN_SPLITS {
            let plan = PlannedStart {
                split,
                duration: 0.5,
                envelope_share: 0.5,
                demanded_input: 0.1,
                growth_share: PlannedStart::growth_share(&f, 0.0, split),
                top_drift: 0.1,
            };
            let start = StartWidening::planned(&f, 0.0, plan, 0.2);
            assert!(start.holds && start.factor == split, "{start:?}");
            let h = 1e-6;
            let mut grows = f64::NEG_INFINITY;
            for i in 0..4000 {
                let t = i as f64 * 1e-3 + h;
                let r = start.radius(&f, t);
                assert!(r >= split * f.radius(t) * (1.0 - 1e-12), "{split} t = {t}");
                let envelope = PlannedStart::envelope(&f, 0.0, split, t);
                assert!(
                    (f.radius(t) - r - envelope).abs() < 1e-15,
                    "{split} t = {t}"
                );
                let rate = (start.radius(&f, t + h) - start.radius(&f, t - h)) / (2.0 * h) / r;
                assert!(-rate <= c * (1.0 + 1e-6), "{split} t = {t}: {rate}");
                grows = grows.max(rate / c);
            }
            assert!(
                grows <= plan.growth_share + 1e-6,
                "{split}: {grows} vs {plan:?}"
            );
            assert!(plan.growth_share <= 1.0, "{plan:?}");
        }
    }

    #[test]
    fn a_start_that_fits_is_not_widened_and_one_that_cannot_is_reported() {
        let f = funnel();
        let fits = StartWidening::choose(&f, 0.0, 0.0, |_| 0.5 * START_MARGIN);
        assert_eq!((fits.factor, fits.extra, fits.holds), (1.0, 0.0, true));
        assert_eq!(fits.radius(&f, 0.3), f.radius(0.3));
        let never = StartWidening::choose(&f, 0.0, 0.0, |_| f64::NAN);
        assert!(!never.holds && never.factor >= WIDENING_LIMIT, "{never:?}");
    }
}
