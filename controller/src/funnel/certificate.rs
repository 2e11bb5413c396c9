//! The setup certificate of the non-minimum-phase law (`docs/funnel-feedback.md` §6): the
//! sampled-data criterion on the top levels, computed for the scenario along the reference, with
//! the lowest admissible control rate and the slack of every condition. Setup only (allocates).

use funnelrt_shared::funnel::ExponentialFunnel;
use funnelrt_shared::table::TableSample;

use super::gain::chain_gain_slope;
use super::non_minimum_phase::{CONTRACTION_LIMIT, ChainDesign, TOP_LEVEL_RANGE};
use super::schedule::NewOutputSchedule;

/// A⁻¹(a) for a ≥ 0: the e in [0, 1) with e/(1 − e²) = a.
pub fn chain_gain_inverse(a: f64) -> f64 {
    if a <= 0.0 {
        0.0
    } else {
        (-1.0 + (1.0 + 4.0 * a * a).sqrt()) / (2.0 * a)
    }
}

/// Everything setup computed and checked for the non-minimum-phase law of one scenario.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct Certificate {
    /// The sampled-data criterion of the top levels.
    pub sampled: SampledCriterion,
}

impl std::fmt::Display for Certificate {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let s = &self.sampled;
        write!(
            f,
            "sampled top levels: T w k = {:.3}, linear point e* = {:.3}, needed level {:.3} \
             (feedforward demand A = {:.3} / {:.3}), lowest admissible rate {:.1} Hz, rate {} Hz \
             ({})",
            s.product,
            s.linear_point,
            s.needed_level,
            s.feedforward_demand[0],
            s.feedforward_demand[1],
            s.lowest_admissible_rate_hz,
            s.rate_hz,
            if s.covered() {
                "covered"
            } else {
                "NOT covered: raise control.rate_hz"
            }
        )
    }
}

/// The sampled-data criterion of the top levels, evaluated for one scenario and rate.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct SampledCriterion {
    /// The scenario's control rate (Hz).
    pub rate_hz: f64,
    /// T ω k.
    pub product: f64,
    /// The limit on the local per-sample gain T ω k A′(e) ([`CONTRACTION_LIMIT`]).
    pub contraction_limit: f64,
    /// The top levels' linear point e*: T ω k A′(e*) = limit.
    pub linear_point: f64,
    /// max_t of the value A(e_top) the top level of the χ chain and of the other chains must
    /// hold to produce the feedforward input when the law runs without it (0 with it):
    /// ϕχ |(A S u_ff)_M| / (ω³ k) and ϕc |(A S u_ff)_j| / (ω² k).
    pub feedforward_demand: [f64; 2],
    /// The level the top level must reach with the continuous-time gain function:
    /// max(ē_top = [`TOP_LEVEL_RANGE`], A⁻¹(demand)).
    pub needed_level: f64,
    /// The lowest admissible rate ω k A′(needed level)/limit (Hz).
    pub lowest_admissible_rate_hz: f64,
    /// rate − lowest admissible rate (Hz): negative when the scenario's rate is not covered.
    pub rate_slack_hz: f64,
}

impl SampledCriterion {
    /// The criterion for `design` along the reference rows (feedforward demand counted unless
    /// the law runs with the feedforward).
    pub fn evaluate<const N: usize, const M: usize, const E: usize>(
        design: &ChainDesign,
        schedule: &NewOutputSchedule<M>,
        funnel: &ExponentialFunnel,
        rows: &[TableSample<N, M, E>],
        rate_hz: f64,
        with_feedforward: bool,
    ) -> Self {
        let (w, k) = (design.omega, design.gain);
        let mut demand = [0.0f64; 2];
        if !with_feedforward {
            for (row, s) in rows.iter().zip(schedule.samples()) {
                let Some(gain) = s.gain_inv.try_inverse() else {
                    continue;
                };
                let v = gain * row.u_ff;
                let rho = funnel.radius(row.t);
                demand[0] =
                    demand[0].max(v[M - 1].abs() / (design.scale_chi * rho * w.powi(3) * k));
                for j in 0..M - 1 {
                    demand[1] = demand[1].max(v[j].abs() / (design.scale_other * rho * w * w * k));
                }
            }
        }
        let needed = demand
            .iter()
            .map(|&a| chain_gain_inverse(a))
            .fold(TOP_LEVEL_RANGE, f64::max);
        let lowest = w * k * chain_gain_slope(needed) / CONTRACTION_LIMIT;
        Self {
            rate_hz,
            product: w * k / rate_hz,
            contraction_limit: CONTRACTION_LIMIT,
            linear_point: design.top.linear_point(),
            feedforward_demand: demand,
            needed_level: needed,
            lowest_admissible_rate_hz: lowest,
            rate_slack_hz: rate_hz - lowest,
        }
    }

    /// True when the scenario's rate is at or above the lowest admissible rate.
    pub fn covered(&self) -> bool {
        self.rate_slack_hz >= 0.0
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::funnel::gain::chain_gain;

    #[test]
    fn the_inverse_gain_function_inverts_a() {
        for e in [0.0, 0.1, 0.5, 0.78, 0.99] {
            assert!((chain_gain_inverse(chain_gain(e)) - e).abs() < 1e-12, "{e}");
        }
    }
}
