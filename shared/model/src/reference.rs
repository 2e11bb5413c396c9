//! Reference trajectories y_ref(t) with analytic time derivatives.
//!
//! The feedforward needs y_ref, y_ref', y_ref'' (and higher derivatives for the laws of higher
//! relative degree), so every reference is a smooth closed-form function.

use crate::model::Vector;

/// Highest derivative order a reference provides (derivatives 0..=MAX_ORDER).
pub const MAX_ORDER: usize = 4;

/// A reference trajectory for `M` outputs.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Reference<const M: usize> {
    /// `y_ref(t) = offset + amplitude · cos(ω t)` in every output.
    Cosine {
        /// Constant offset per output.
        offset: Vector<M>,
        /// Amplitude per output.
        amplitude: Vector<M>,
        /// Angular frequency ω (rad/s).
        omega: f64,
    },
    /// Rest to rest from `start` to `start + displacement` during `[t_start, t_end]` with the
    /// degree-7 smoothstep `35τ⁴ − 84τ⁵ + 70τ⁶ − 20τ⁷`, τ = (t − t_start)/(t_end − t_start).
    RestToRest {
        /// Output at rest before the move.
        start: Vector<M>,
        /// Change of the output over the move.
        displacement: Vector<M>,
        /// Start of the move (s).
        t_start: f64,
        /// End of the move (s), > t_start.
        t_end: f64,
    },
}

/// Degree-7 smoothstep and its derivatives with respect to τ, `[s, s', …, s⁗]`, on [0, 1];
/// constant outside.
fn smoothstep7(tau: f64) -> [f64; MAX_ORDER + 1] {
    if tau <= 0.0 {
        return [0.0; MAX_ORDER + 1];
    }
    if tau >= 1.0 {
        let mut s = [0.0; MAX_ORDER + 1];
        s[0] = 1.0;
        return s;
    }
    let t = tau;
    let t2 = t * t;
    let t3 = t2 * t;
    [
        t2 * t2 * (35.0 - 84.0 * t + 70.0 * t2 - 20.0 * t3),
        t3 * (140.0 - 420.0 * t + 420.0 * t2 - 140.0 * t3),
        t2 * (420.0 - 1680.0 * t + 2100.0 * t2 - 840.0 * t3),
        t * (840.0 - 5040.0 * t + 8400.0 * t2 - 4200.0 * t3),
        840.0 - 10080.0 * t + 25200.0 * t2 - 16800.0 * t3,
    ]
}

impl<const M: usize> Reference<M> {
    /// `y_ref` and its derivatives of order 0..=MAX_ORDER at time `t` (s).
    ///
    /// # Allocation
    /// None.
    pub fn evaluate(&self, t: f64) -> [Vector<M>; MAX_ORDER + 1] {
        let mut out = [Vector::<M>::zeros(); MAX_ORDER + 1];
        match *self {
            Reference::Cosine {
                offset,
                amplitude,
                omega,
            } => {
                let (s, c) = (omega * t).sin_cos();
                let phases = [c, -s, -c, s, c];
                let mut scale = 1.0;
                for (k, o) in out.iter_mut().enumerate() {
                    *o = amplitude * (phases[k] * scale);
                    scale *= omega;
                }
                out[0] += offset;
            }
            Reference::RestToRest {
                start,
                displacement,
                t_start,
                t_end,
            } => {
                let duration = t_end - t_start;
                let s = smoothstep7((t - t_start) / duration);
                let mut scale = 1.0;
                for (k, o) in out.iter_mut().enumerate() {
                    *o = displacement * (s[k] * scale);
                    scale /= duration;
                }
                out[0] += start;
            }
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn check_derivatives<const M: usize>(r: &Reference<M>, times: &[f64]) {
        let h = 1e-5;
        for &t in times {
            let d = r.evaluate(t);
            let p = r.evaluate(t + h);
            let m = r.evaluate(t - h);
            for k in 1..=MAX_ORDER {
                let fd = (p[k - 1] - m[k - 1]) / (2.0 * h);
                let err = (fd - d[k]).norm();
                assert!(
                    err <= 1e-5 * d[k].norm().max(1.0),
                    "order {k} at t={t}: {err}"
                );
            }
        }
    }

    #[test]
    fn cosine_derivatives_match_central_differences() {
        let r = Reference::<1>::Cosine {
            offset: Vector::<1>::new(0.3),
            amplitude: Vector::<1>::new(1.0),
            omega: 1.3,
        };
        check_derivatives(&r, &[0.0, 0.7, 2.0, 9.0]);
    }

    #[test]
    fn rest_to_rest_derivatives_match_central_differences_and_end_at_rest() {
        let r = Reference::<2>::RestToRest {
            start: Vector::<2>::new(0.0, 0.48),
            displacement: Vector::<2>::new(0.06, -0.04),
            t_start: 1.0,
            t_end: 2.0,
        };
        check_derivatives(&r, &[0.5, 1.1, 1.5, 1.9, 2.5]);
        let end = r.evaluate(2.0);
        assert!((end[0] - Vector::<2>::new(0.06, 0.44)).norm() < 1e-15);
        let start = r.evaluate(1.0);
        for (e, s) in end.iter().zip(&start).take(4).skip(1) {
            assert!(e.norm() < 1e-9 && s.norm() < 1e-9);
        }
    }
}
