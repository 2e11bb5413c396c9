//! Re-entry into the funnel after a gap in the measurements (`docs/faults.md`): funnel
//! control's own answer to an error that is outside its funnel when the loop resumes.
//!
//! On the first step after [`crate::ControlLaw::resume`] the law evaluates its levels at the
//! prescribed radius ρ_p(t_r). Where the largest of them is inside (< 1) the prescribed funnel
//! holds and nothing changes. Where it is on or outside, the funnel is re-opened from the
//! current error: ρ(t) = ρ_p(t) + X e^{−(t − t_r)/τ}, with X the smallest excess (found by
//! doubling and bisection, bounded) that puts the largest level at [`REENTRY_LEVEL`], and τ the
//! prescribed funnel's time constant, so the re-opened funnel shrinks back onto the prescribed
//! one as fast as the prescribed one shrinks. The prescribed funnel counts as restored once
//! the excess is below [`REENTRY_END`] of ρ_p; the law then acts on ρ_p again (a jump of at
//! most that share in the radius). The law reports the radius it acts on in its tracking, so
//! the recordings show every interval in which the prescribed funnel was suspended.

/// The largest level, as a share of its funnel, that a re-opened funnel puts the error at: the
/// middle of the funnel, where the gain functions are still mild (α(0.25) = 4/3).
pub const REENTRY_LEVEL: f64 = 0.5;

/// The re-opened funnel counts as closed back onto the prescribed one once its excess is below
/// this share of the prescribed radius.
pub const REENTRY_END: f64 = 1e-3;

/// Doublings and bisection steps of the search for the excess (each halves the bracket; 60
/// bisections reach the f64 resolution of any bracket).
const SEARCH_STEPS: usize = 60;

/// The re-entry state of a funnel law: whether the next step is the first after a resume, and
/// the re-opened funnel if one is in force. Part of the law's mutable state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Reentry {
    pending: bool,
    /// (t_r in s, the excess X at t_r in the output's unit).
    opened: Option<(f64, f64)>,
}

impl Reentry {
    /// The loop resumed after a gap: the next step checks its levels against the funnel.
    ///
    /// # Allocation
    /// None.
    pub fn resume(&mut self) {
        self.pending = true;
    }

    /// Whether a re-opened funnel is in force (the prescribed funnel is suspended).
    pub fn suspended(&self) -> bool {
        self.opened.is_some()
    }

    /// The radius the law acts on at `t` (s), given the prescribed radius ρ_p(t) and the
    /// prescribed time constant τ (s); closes the re-opened funnel once its excess is below
    /// [`REENTRY_END`] of ρ_p (or time went back: a restarted plant).
    ///
    /// # Allocation
    /// None.
    pub fn radius(&mut self, prescribed: f64, t: f64, tau: f64) -> f64 {
        let Some((t_r, excess)) = self.opened else {
            return prescribed;
        };
        let x = excess * (-(t - t_r) / tau).exp();
        if t < t_r || x.is_nan() || x < REENTRY_END * prescribed {
            self.opened = None;
            return prescribed;
        }
        prescribed + x
    }

    /// On the first step after a resume (else `rho` unchanged): with `worst(ρ)` the largest
    /// level of the law at radius ρ (as a share of its funnel; non-increasing in ρ), `rho` the
    /// radius in force and `prescribed` the prescribed one at `t`, re-opens the funnel when
    /// `worst(rho) ≥ 1`, to the smallest radius with `worst ≤ REENTRY_LEVEL` (bounded search),
    /// and returns the radius to act on.
    ///
    /// # Allocation
    /// None.
    pub fn reenter(
        &mut self,
        t: f64,
        prescribed: f64,
        rho: f64,
        worst: impl Fn(f64) -> f64,
    ) -> f64 {
        if !std::mem::take(&mut self.pending) {
            return rho;
        }
        let first = worst(rho);
        if first < 1.0 || first.is_nan() {
            return rho;
        }
        let (mut low, mut high) = (rho, 2.0 * rho);
        for _ in 0..SEARCH_STEPS {
            if worst(high) <= REENTRY_LEVEL {
                break;
            }
            low = high;
            high *= 2.0;
        }
        for _ in 0..SEARCH_STEPS {
            let mid = 0.5 * (low + high);
            if worst(mid) <= REENTRY_LEVEL {
                high = mid;
            } else {
                low = mid;
            }
        }
        self.opened = Some((t, high - prescribed));
        high
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A level a/ρ: the re-opened radius puts it at the re-entry level, and the funnel shrinks
    /// back onto the prescribed one with the prescribed time constant.
    #[test]
    fn an_error_outside_reopens_the_funnel_at_half_and_it_closes_onto_the_prescribed_one() {
        let (tau, rho_p, a) = (0.2, 0.002, 0.006);
        let mut r = Reentry::default();
        r.resume();
        let rho = r.reenter(4.0, rho_p, rho_p, |rho| a / rho);
        assert!((a / rho - REENTRY_LEVEL).abs() < 1e-9, "level {}", a / rho);
        assert!(r.suspended());
        // One time constant later the excess is e^-1 of what it was.
        let later = r.radius(rho_p, 4.0 + tau, tau);
        let expected = rho_p + (rho - rho_p) * (-1.0f64).exp();
        assert!((later - expected).abs() < 1e-15, "{later} vs {expected}");
        // Closed once the excess is below REENTRY_END of the radius.
        let end = 4.0 + tau * ((rho - rho_p) / (REENTRY_END * rho_p)).ln();
        assert!(r.radius(rho_p, end - 1e-6, tau) > rho_p);
        assert_eq!(r.radius(rho_p, end + 1e-6, tau), rho_p);
        assert!(!r.suspended());
    }

    #[test]
    fn an_error_inside_keeps_the_prescribed_funnel_and_only_the_step_after_a_resume_checks() {
        let mut r = Reentry::default();
        // Not resumed: even a level outside is left to the law's own saturation.
        assert_eq!(r.reenter(1.0, 0.002, 0.002, |_| 5.0), 0.002);
        r.resume();
        assert_eq!(r.reenter(1.0, 0.002, 0.002, |rho| 0.0019 / rho), 0.002);
        assert!(!r.suspended());
    }
}
