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
//! with w0 ≥ 0 chosen at the first sample t0 as the smallest value (on a geometric grid) that
//! puts every level inside its lemma bound with the margin [`START_MARGIN`]. Because the extra
//! term decays at the rate c, −ρ̃′/ρ̃ is a mediant of −ρ_y′/ρ_y ≤ c and c, so it never exceeds c:
//! μ̄ and with it the lemma's bounds ē0, ē1, Q̄ and the sizing are those of ρ_y, unchanged.
//! The chains then certify ‖δy‖ < F ρ̃(t) + residual, wider than ρ_y by F w0 e^{−c(t−t0)}
//! while the extra term lasts; w0 = 0 when the start already fits (the filed runs).

use super::certificate::funnel_growth_rate;
use funnelrt_shared::funnel::ExponentialFunnel;

/// Each level must start inside this share of its bound (ē0, ē1, Q̄, ē_top): the chains then
/// start where α(e²) ≈ 1, so a widened start is corrected by the linear chain (at 0.9 the
/// lower levels' α of up to 1.6 made the non-minimum-phase undershoot of a 10 mm start on
/// B-mismatch 13.6 mm instead of 13.0 mm, `docs/funnel-feedback.md` §5c).
pub const START_MARGIN: f64 = 0.3;

/// Ratio between successive widening factors tried at the first sample (the grid of w0).
pub const WIDENING_STEP: f64 = 1.05;

/// Largest widening factor ρ̃(t0)/ρ_y(t0) tried; a start that needs more is reported as not
/// satisfying (I) and runs with this widening.
pub const WIDENING_LIMIT: f64 = 1.0e4;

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
    /// Whether every level starts inside START_MARGIN of its bound with this widening
    /// (hypothesis (I)).
    pub holds: bool,
    /// The largest share |e_k(t0)|/bound_k over the levels after the widening.
    pub worst_share: f64,
}

impl StartWidening {
    /// The smallest factor G on the grid 1, 1.05, 1.05², … (up to [`WIDENING_LIMIT`]) with
    /// `share(G ρ_y(t0)) ≤ START_MARGIN`, where `share(ρ̃)` is the largest |e_k|/bound_k of the
    /// first sample's levels on the radius ρ̃.
    ///
    /// # Allocation
    /// None (a bounded loop of at most ~190 evaluations, at the first sample only).
    pub fn choose(funnel: &ExponentialFunnel, t0: f64, mut share: impl FnMut(f64) -> f64) -> Self {
        let rho = funnel.radius(t0);
        let fits = |worst: f64| worst <= START_MARGIN; // false for NaN
        let mut factor = 1.0;
        let mut worst = share(rho);
        while !fits(worst) && factor < WIDENING_LIMIT {
            factor *= WIDENING_STEP;
            worst = share(factor * rho);
        }
        Self {
            t0,
            factor,
            extra: (factor - 1.0) * rho,
            decay: funnel_growth_rate(funnel),
            holds: fits(worst),
            worst_share: worst,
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
        let start = StartWidening::choose(&f, 0.0, |rho| 0.05 / rho);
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

    #[test]
    fn a_start_that_fits_is_not_widened_and_one_that_cannot_is_reported() {
        let f = funnel();
        let fits = StartWidening::choose(&f, 0.0, |_| 0.5 * START_MARGIN);
        assert_eq!((fits.factor, fits.extra, fits.holds), (1.0, 0.0, true));
        assert_eq!(fits.radius(&f, 0.3), f.radius(0.3));
        let never = StartWidening::choose(&f, 0.0, |_| f64::NAN);
        assert!(!never.holds && never.factor >= WIDENING_LIMIT, "{never:?}");
    }
}
