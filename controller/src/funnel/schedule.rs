//! The new output of the non-minimum-phase law, precomputed along the feedforward reference
//! (`docs/funnel-feedback.md` §3). Built once at setup (allocates); read by the law in its
//! step (does not).
//!
//! With one internal degree of freedom z = η1 (`crate::internal`), the internal dynamics
//! linearized along the reference are, in the chart (z, z'),
//!
//! ```text
//! δz'' = a δz + b δz' + cᵀ δy + dᵀ δy' + hᵀ δy''                    (time-varying a..h)
//! ```
//!
//! and the new output
//!
//! ```text
//! χ = l1 δz + δz' − hᵀ δy' + kᵀ δy,   k = −(d − h' + λ h),   λ = l1 + b,
//! l1' = l1² + b l1 − a            (Riccati, integrated backward from the frozen root)
//! ```
//!
//! satisfies exactly (for the linearization) `χ' = λ χ + pᵀ δy` with `p = c + k' − λ k`: χ
//! has relative degree 3, its derivative contains only χ and δy, and χ ≡ 0, δy ≡ 0 leaves the
//! stable mode only.

use funnelrt_shared::model::dynamics::AffineDynamics;
use funnelrt_shared::model::linalg::solve;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::signals::ControlStatus;
use funnelrt_shared::table::TableSample;

use crate::internal::{InternalError, ZeroDynamics};

/// The new output's coefficients and reference at one grid time. Plain data, `Copy`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScheduleSample<const M: usize> {
    /// y_ref (m).
    pub y: Vector<M>,
    /// y_ref' (m/s).
    pub dy: Vector<M>,
    /// z_ref = η1_ref (rad or m).
    pub z: f64,
    /// z_ref' (rad/s or m/s).
    pub dz: f64,
    /// l1: weight of δz in χ (1/s).
    pub l1: f64,
    /// l1' (1/s²).
    pub dl1: f64,
    /// h: weight of −δy' in χ (z-unit per output unit).
    pub h: Vector<M>,
    /// k: weight of δy in χ.
    pub k: Vector<M>,
    /// k'.
    pub dk: Vector<M>,
    /// λ: rate of the unstable mode along the reference (1/s).
    pub lambda: f64,
    /// λ' (1/s²).
    pub dlambda: f64,
    /// p: χ' = λ χ + pᵀ δy.
    pub p: Vector<M>,
    /// p'.
    pub dp: Vector<M>,
    /// (A S)⁻¹: inverse high-frequency gain of the new output, A = [directions; pᵀ].
    pub gain_inv: Matrix<M, M>,
}

impl<const M: usize> ScheduleSample<M> {
    fn lerp(&self, o: &Self, f: f64) -> Self {
        let g = 1.0 - f;
        Self {
            y: self.y * g + o.y * f,
            dy: self.dy * g + o.dy * f,
            z: self.z * g + o.z * f,
            dz: self.dz * g + o.dz * f,
            l1: self.l1 * g + o.l1 * f,
            dl1: self.dl1 * g + o.dl1 * f,
            h: self.h * g + o.h * f,
            k: self.k * g + o.k * f,
            dk: self.dk * g + o.dk * f,
            lambda: self.lambda * g + o.lambda * f,
            dlambda: self.dlambda * g + o.dlambda * f,
            p: self.p * g + o.p * f,
            dp: self.dp * g + o.dp * f,
            gain_inv: self.gain_inv * g + o.gain_inv * f,
        }
    }
}

/// Why the new output cannot be built along a reference.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum ScheduleError {
    /// The table is too short to differentiate along.
    #[error("the feedforward table has {0} rows; the new output needs at least 3")]
    TooShort(usize),
    /// Linearizing the internal dynamics failed.
    #[error("t = {t} s: linearizing the internal dynamics: {source}")]
    Internal {
        /// Reference time (s).
        t: f64,
        /// What failed.
        source: InternalError,
    },
    /// The frozen internal dynamics are not a saddle: the law is built for one unstable and one
    /// stable mode.
    #[error(
        "t = {t} s: the internal dynamics have no real unstable eigenvalue (a = {a:.4}, b = {b:.4}: \
         s^2 - b s - a = 0); use law = \"minimum-phase\" if they are stable"
    )]
    NoUnstableMode {
        /// Reference time (s).
        t: f64,
        /// Coefficient a of δz.
        a: f64,
        /// Coefficient b of δz'.
        b: f64,
    },
    /// p = 0 or A = [directions; p̂ᵀ] singular: the new output does not have relative degree 3
    /// or the original output cannot be recovered from it.
    #[error(
        "t = {t} s: the new output loses relative degree 3 or the original output cannot be \
         recovered (|p| = {p_norm:.3e}, A = [directions; p^T] singular)"
    )]
    Degenerate {
        /// Reference time (s).
        t: f64,
        /// |p| there.
        p_norm: f64,
    },
    /// The dynamics could not be evaluated at a reference state.
    #[error("t = {t} s: {source}")]
    Dynamics {
        /// Reference time (s).
        t: f64,
        /// What failed.
        source: funnelrt_shared::model::dynamics::DynamicsError,
    },
}

/// The new output along the whole reference, on the table's uniform grid.
#[derive(Clone, Debug, PartialEq)]
pub struct NewOutputSchedule<const M: usize> {
    t0: f64,
    period: f64,
    samples: Vec<ScheduleSample<M>>,
    /// Rows 0..M−1: the constant unit directions c_j of the other new outputs c_jᵀ δy (orthogonal
    /// to the mean direction of p); the last row is unused (zero).
    pub directions: Matrix<M, M>,
    /// max_t ‖[directions; p̂ᵀ]⁻¹‖_F: the factor from the new outputs to ‖δy‖.
    pub recovery: f64,
    /// min_t |p| (units of χ per unit of y per s).
    pub p_min: f64,
    /// max_t λ (1/s).
    pub lambda_max: f64,
    /// Range of the frozen unstable eigenvalue along the reference (1/s).
    pub frozen_unstable: [f64; 2],
    /// Range of the frozen stable eigenvalue along the reference (1/s).
    pub frozen_stable: [f64; 2],
}

/// Central differences on a uniform grid (one-sided at the ends).
fn derivative<T>(values: &[T], period: f64) -> Vec<T>
where
    T: Copy + std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T>,
{
    let n = values.len();
    (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(1), (i + 1).min(n - 1));
            (values[hi] - values[lo]) * (1.0 / ((hi - lo) as f64 * period))
        })
        .collect()
}

impl<const M: usize> NewOutputSchedule<M> {
    /// Builds the schedule along the reference rows `table` (uniform grid of `period` from
    /// `t0`) for the internal dynamics `zd` (one internal degree of freedom).
    pub fn build<Mdl, const N: usize, const L: usize, const E: usize>(
        zd: &ZeroDynamics<'_, Mdl, N, L, M, 1>,
        table: &[TableSample<N, M, E>],
        period: f64,
    ) -> Result<Self, ScheduleError>
    where
        Mdl: Model<N, L, M>,
    {
        let n = table.len();
        if n < 3 {
            return Err(ScheduleError::TooShort(n));
        }
        // 1. Linearization and gain at every row.
        struct Row<const M: usize> {
            a: f64,
            b: f64,
            c: Vector<M>,
            d: Vector<M>,
            h: Vector<M>,
            gain: Matrix<M, M>,
        }
        let mut rows = Vec::with_capacity(n);
        let mut frozen_unstable = [f64::INFINITY, f64::NEG_INFINITY];
        let mut frozen_stable = [f64::INFINITY, f64::NEG_INFINITY];
        for s in table {
            let z = Vector::<2>::new(
                zd.coords.position_level(&s.q)[0],
                (zd.coords.position * s.v)[0],
            );
            let (a_mat, [by, bdy, bddy]) = zd
                .jacobians(&[s.y, s.dy, s.ddy], &z, &s.q)
                .map_err(|source| ScheduleError::Internal { t: s.t, source })?;
            let (a, b) = (a_mat[(1, 0)], a_mat[(1, 1)]);
            let disc = b * b + 4.0 * a;
            let root = disc.max(0.0).sqrt();
            let lambda_u = 0.5 * (b + root);
            if !(disc > 0.0 && lambda_u > 0.0) {
                return Err(ScheduleError::NoUnstableMode { t: s.t, a, b });
            }
            let lambda_s = 0.5 * (b - root);
            frozen_unstable = [
                frozen_unstable[0].min(lambda_u),
                frozen_unstable[1].max(lambda_u),
            ];
            frozen_stable = [
                frozen_stable[0].min(lambda_s),
                frozen_stable[1].max(lambda_s),
            ];
            let dynamics = AffineDynamics::evaluate(zd.model, &s.q, &s.v, &Vector::<N>::zeros())
                .map_err(|source| ScheduleError::Dynamics { t: s.t, source })?;
            rows.push(Row {
                a,
                b,
                c: by.row(1).transpose(),
                d: bdy.row(1).transpose(),
                h: bddy.row(1).transpose(),
                gain: dynamics.gain,
            });
        }
        // 2. Riccati l1' = l1² + b l1 − a backward from the frozen unstable root (stable
        //    backward: its linearization has rate +sqrt(b² + 4a) forward). RK4, coefficients
        //    linear between rows.
        let mut l1 = vec![0.0; n];
        let last = &rows[n - 1];
        l1[n - 1] = 0.5 * (last.b + (last.b * last.b + 4.0 * last.a).sqrt()) - last.b;
        let rhs = |l: f64, a: f64, b: f64| l * l + b * l - a;
        for i in (1..n).rev() {
            let (hi, lo) = (&rows[i], &rows[i - 1]);
            let (am, bm) = (0.5 * (hi.a + lo.a), 0.5 * (hi.b + lo.b));
            let dt = -period;
            let x = l1[i];
            let k1 = rhs(x, hi.a, hi.b);
            let k2 = rhs(x + 0.5 * dt * k1, am, bm);
            let k3 = rhs(x + 0.5 * dt * k2, am, bm);
            let k4 = rhs(x + dt * k3, lo.a, lo.b);
            l1[i - 1] = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        // 3. λ, k, p and their rates.
        let h: Vec<Vector<M>> = rows.iter().map(|r| r.h).collect();
        let dh = derivative(&h, period);
        let lambda: Vec<f64> = rows.iter().zip(&l1).map(|(r, l)| l + r.b).collect();
        let k: Vec<Vector<M>> = (0..n)
            .map(|i| -(rows[i].d - dh[i] + h[i] * lambda[i]))
            .collect();
        let dk = derivative(&k, period);
        let p: Vec<Vector<M>> = (0..n)
            .map(|i| rows[i].c + dk[i] - k[i] * lambda[i])
            .collect();
        let dlambda = derivative(&lambda, period);
        let dp = derivative(&p, period);
        // 4. Directions of the other new outputs: orthonormal complement of the mean p̂.
        let first = p[n / 2];
        let mean = p.iter().fold(Vector::<M>::zeros(), |acc, pi| {
            let s = if pi.dot(&first) >= 0.0 { 1.0 } else { -1.0 };
            acc + pi.normalize() * s
        });
        let mean = if mean.norm() > 0.0 {
            mean.normalize()
        } else {
            first.normalize()
        };
        let mut directions = Matrix::<M, M>::zeros();
        let mut found = 0;
        for j in 0..M {
            if found + 1 >= M {
                break;
            }
            let mut c = Vector::<M>::zeros();
            c[j] = 1.0;
            c -= mean * mean.dot(&c);
            for r in 0..found {
                let prev = directions.row(r).transpose();
                c -= prev * prev.dot(&c);
            }
            if c.norm() > 1e-6 {
                directions.set_row(found, &c.normalize().transpose());
                found += 1;
            }
        }
        // 5. Recovery factor and inverse gain of the new output.
        let mut samples = Vec::with_capacity(n);
        let mut recovery: f64 = 0.0;
        let mut p_min = f64::INFINITY;
        let mut lambda_max = f64::NEG_INFINITY;
        for i in 0..n {
            let t = table[i].t;
            let p_norm = p[i].norm();
            let degenerate = ScheduleError::Degenerate { t, p_norm };
            if !(p_norm > 0.0 && p_norm.is_finite()) {
                return Err(degenerate);
            }
            let mut a = directions;
            a.set_row(M - 1, &(p[i] / p_norm).transpose());
            let a_inv = solve(&a, &Matrix::<M, M>::identity()).ok_or(degenerate.clone())?;
            recovery = recovery.max(a_inv.norm());
            a.set_row(M - 1, &p[i].transpose());
            let gain_inv =
                solve(&(a * rows[i].gain), &Matrix::<M, M>::identity()).ok_or(degenerate)?;
            p_min = p_min.min(p_norm);
            lambda_max = lambda_max.max(lambda[i]);
            let s = &table[i];
            samples.push(ScheduleSample {
                y: s.y,
                dy: s.dy,
                z: z_of(zd, s),
                dz: (zd.coords.position * s.v)[0],
                l1: l1[i],
                dl1: l1[i] * l1[i] + rows[i].b * l1[i] - rows[i].a,
                h: h[i],
                k: k[i],
                dk: dk[i],
                lambda: lambda[i],
                dlambda: dlambda[i],
                p: p[i],
                dp: dp[i],
                gain_inv,
            });
        }
        Ok(Self {
            t0: table[0].t,
            period,
            samples,
            directions,
            recovery,
            p_min,
            lambda_max,
            frozen_unstable,
            frozen_stable,
        })
    }

    /// The rows of the schedule (one per table row).
    pub fn samples(&self) -> &[ScheduleSample<M>] {
        &self.samples
    }

    /// Time of the first row (s).
    pub fn t0(&self) -> f64 {
        self.t0
    }

    /// Grid period (s).
    pub fn period(&self) -> f64 {
        self.period
    }

    /// The schedule at time `t`, linear between rows; outside the grid the end row and
    /// [`ControlStatus::OUTSIDE_TABLE`].
    ///
    /// # Allocation
    /// None.
    pub fn at(&self, t: f64, status: &mut ControlStatus) -> ScheduleSample<M> {
        let x = (t - self.t0) / self.period;
        let last = self.samples.len() - 1;
        // Tolerate rounding of t on the grid ends.
        if !(x >= -1e-9 && x <= last as f64 + 1e-9) {
            status.insert(ControlStatus::OUTSIDE_TABLE);
        }
        let x = x.clamp(0.0, last as f64);
        let i = (x.floor() as usize).min(last - 1);
        self.samples[i].lerp(&self.samples[i + 1], x - i as f64)
    }
}

fn z_of<Mdl, const N: usize, const L: usize, const M: usize, const E: usize>(
    zd: &ZeroDynamics<'_, Mdl, N, L, M, 1>,
    s: &TableSample<N, M, E>,
) -> f64 {
    zd.coords.position_level(&s.q)[0]
}
