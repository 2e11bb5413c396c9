//! The decay factor β = 1 − e^{−Δt/τ} of the law's first-order stages (observers, filters, the
//! adaptive bias), remembered for the last few sample spacings.

/// β = 1 − e^{−Δt/τ} for one time constant τ, remembered for the last four Δt. At a fixed
/// control rate the spacing of the sample times t_k = k T, in seconds, takes a handful of
/// values (the rounding of k T), so the exponential is evaluated a few times per run instead
/// of once per step; the factor is the direct evaluation bit for bit.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DecayFactor {
    tau: f64,
    seen: [(f64, f64); 4],
    next: usize,
}

impl DecayFactor {
    /// The factor of the time constant `tau` (s), nothing remembered yet.
    pub fn new(tau: f64) -> Self {
        Self {
            tau,
            seen: [(f64::NAN, f64::NAN); 4],
            next: 0,
        }
    }

    /// The time constant τ (s).
    pub fn tau(&self) -> f64 {
        self.tau
    }

    /// β = 1 − e^{−Δt/τ} for the spacing `dt` (s).
    ///
    /// # Allocation
    /// None.
    pub fn at(&mut self, dt: f64) -> f64 {
        if let Some(&(_, beta)) = self.seen.iter().find(|(d, _)| *d == dt) {
            return beta;
        }
        let beta = -(-dt / self.tau).exp_m1();
        self.seen[self.next] = (dt, beta);
        self.next = (self.next + 1) % self.seen.len();
        beta
    }
}

#[cfg(test)]
mod tests {
    use super::DecayFactor;

    #[test]
    fn the_remembered_factor_is_the_direct_evaluation_bit_for_bit() {
        let mut f = DecayFactor::new(0.005);
        for k in 1..3000u64 {
            let dt = (k * 1_000_000) as f64 * 1e-9 - ((k - 1) * 1_000_000) as f64 * 1e-9;
            assert_eq!(f.at(dt).to_bits(), (-(-dt / 0.005f64).exp_m1()).to_bits());
        }
        assert_eq!(f.at(0.25), -(-0.25f64 / 0.005).exp_m1());
    }
}
