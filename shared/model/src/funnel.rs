//! Funnel functions ϕ of `docs/method.md` §1 (system class): the prescribed error bound is
//! ‖e(t)‖ < 1/ϕ(t).
//!
//! The exponential family of `docs/benchmark-systems.md` is 1/ϕ(t) = (ε0 − ε∞) e^{−t/τ} + ε∞.
//! The funnel laws need ϕ and its first derivatives; they follow from the identity ϕ·(1/ϕ) = 1
//! by Leibniz' rule,
//! `ϕ⁽ᵏ⁾ = −ϕ Σ_{j<k} C(k, j) ϕ⁽ʲ⁾ ρ⁽ᵏ⁻ʲ⁾` with ρ = 1/ϕ the funnel radius.

use crate::param::{ParamError, check_positive};

/// The exponentially shrinking funnel 1/ϕ(t) = (ε0 − ε∞) e^{−t/τ} + ε∞ (radius in the output's
/// unit, τ in s).
#[derive(Clone, Copy, Debug, PartialEq)]
#[cfg_attr(feature = "serde", derive(serde::Deserialize))]
#[cfg_attr(feature = "serde", serde(deny_unknown_fields))]
pub struct ExponentialFunnel {
    /// Radius at t = 0, ε0 ≥ ε∞.
    pub eps0: f64,
    /// Radius as t → ∞, ε∞ > 0.
    pub eps_inf: f64,
    /// Time constant of the shrinking (s), > 0.
    pub tau: f64,
}

impl ExponentialFunnel {
    /// Checks the parameters: ε∞ > 0, ε0 ≥ ε∞, τ > 0.
    pub fn validate(&self) -> Result<(), ParamError> {
        check_positive("eps_inf", self.eps_inf)?;
        check_positive("tau", self.tau)?;
        if !(self.eps0.is_finite() && self.eps0 >= self.eps_inf) {
            return Err(ParamError::new("eps0", self.eps0, ">= eps_inf and finite"));
        }
        Ok(())
    }

    /// Funnel radius 1/ϕ(t): the allowed ‖e(t)‖.
    pub fn radius(&self, t: f64) -> f64 {
        (self.eps0 - self.eps_inf) * (-t / self.tau).exp() + self.eps_inf
    }

    /// ϕ(t) and its first `K − 1` time derivatives, `[ϕ, ϕ', ϕ'', …]`.
    ///
    /// # Allocation
    /// None.
    pub fn phi_derivatives<const K: usize>(&self, t: f64) -> [f64; K] {
        // ρ⁽ʲ⁾ = (ε0 − ε∞) (−1/τ)ʲ e^{−t/τ} for j ≥ 1.
        let decay = (self.eps0 - self.eps_inf) * (-t / self.tau).exp();
        let mut rho = [0.0; K];
        let mut factor = 1.0;
        for (j, r) in rho.iter_mut().enumerate() {
            *r = if j == 0 {
                decay + self.eps_inf
            } else {
                decay * factor
            };
            factor *= -1.0 / self.tau;
        }
        let mut phi = [0.0; K];
        if K == 0 {
            return phi;
        }
        phi[0] = 1.0 / rho[0];
        for k in 1..K {
            let mut sum = 0.0;
            let mut binom = 1.0; // C(k, j)
            for j in 0..k {
                sum += binom * phi[j] * rho[k - j];
                binom = binom * (k - j) as f64 / (j + 1) as f64;
            }
            phi[k] = -phi[0] * sum;
        }
        phi
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn phi_derivatives_match_central_differences() {
        let f = ExponentialFunnel {
            eps0: 0.02,
            eps_inf: 0.002,
            tau: 0.2,
        };
        let h = 1e-4;
        for &t in &[0.0, 0.1, 0.5, 2.0] {
            let d: [f64; 4] = f.phi_derivatives(t);
            let p: [f64; 4] = f.phi_derivatives(t + h);
            let m: [f64; 4] = f.phi_derivatives(t - h);
            assert!((d[0] * f.radius(t) - 1.0).abs() < 1e-14);
            for k in 1..4 {
                let fd = (p[k - 1] - m[k - 1]) / (2.0 * h);
                assert!(
                    (fd - d[k]).abs() <= 1e-6 * d[k].abs().max(1.0),
                    "k={k} t={t}: {fd} vs {}",
                    d[k]
                );
            }
        }
    }
}
