//! The new output of the non-minimum-phase law, precomputed along the feedforward reference
//! (`docs/funnel-feedback.md` §3). Built once at setup (allocates); read by the law in its
//! step (does not).
//!
//! With one internal degree of freedom, the internal state in the **momentum chart**
//! x = (z, η2) = (C q − c, N M(q) v) (`crate::internal`) has a rate that contains neither u
//! nor the multipliers at every state (z' = C v, η2' = N Ṁ v + N f). Linearized along the
//! reference,
//!
//! ```text
//! δx' = F δx + G δy + H δy'              (F ∈ R^{2×2}, G, H ∈ R^{2×M} time-varying; no δy'')
//! ```
//!
//! and the new output
//!
//! ```text
//! χ = m δz + n δη2 + kᵀ δy,   (m, n) = n (r, 1),   n = F12,   k = −Hᵀ (m, n)
//! r' = F12 r² + (F22 − F11) r − F21     (Riccati, integrated backward from the frozen root)
//! λ = n'/n + F12 r + F22,   p = Gᵀ (m, n) + k' − λ k
//! ```
//!
//! satisfies `χ' = λ χ + pᵀ δy` for the linearization: χ has relative degree 3, its rate along
//! the nonlinear model is a function of the state alone (no u, no multiplier) at every state,
//! and χ ≡ 0, δy ≡ 0 leaves the stable mode only.

use funnelrt_shared::model::dynamics::{AffineDynamics, DynamicsError, StateTerms};
use funnelrt_shared::model::linalg::solve;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::signals::ControlStatus;
use funnelrt_shared::table::TableSample;

use crate::internal::{InternalCoordinates, InternalError, ZeroDynamics};

/// The new output's coefficients and reference at one grid time. Plain data, `Copy`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ScheduleSample<const M: usize> {
    /// y_ref, y_ref', y_ref'' (m, m/s, m/s²).
    pub y: [Vector<M>; 3],
    /// z_ref = η1_ref and its first two rates (rad or m, per s, per s²).
    pub z: [f64; 3],
    /// η2_ref = N M v_ref and its first two rates (momentum unit, per s, per s²).
    pub eta2: [f64; 3],
    /// m, m', m'': weight of δz in χ (χ-unit per z-unit, per s, per s²).
    pub m: [f64; 3],
    /// n, n', n'': weight of δη2 in χ (n = F12 = ∂z'/∂η2).
    pub n: [f64; 3],
    /// k, k', k'': weight of δy in χ.
    pub k: [Vector<M>; 3],
    /// λ: rate of the unstable mode along the reference (1/s).
    pub lambda: f64,
    /// p: χ' = λ χ + pᵀ δy (linearization).
    pub p: Vector<M>,
    /// (A S)⁻¹: inverse high-frequency gain of the new output, A = [directions; pᵀ].
    pub gain_inv: Matrix<M, M>,
    /// κ, κ', κ'': the direction of an online bias b(t) of k, κ = (p₀ᵀd̂) d̂ (p₀ the unbiased
    /// p, d̂ the free direction): k + b κ is the weight of δy with the bias
    /// (`docs/funnel-feedback.md` §3b, the bias that follows the plant).
    pub kappa: [Vector<M>; 3],
}

fn lerp3<T>(a: &[T; 3], b: &[T; 3], f: f64) -> [T; 3]
where
    T: Copy + std::ops::Add<Output = T> + std::ops::Mul<f64, Output = T>,
{
    let g = 1.0 - f;
    [
        a[0] * g + b[0] * f,
        a[1] * g + b[1] * f,
        a[2] * g + b[2] * f,
    ]
}

impl<const M: usize> ScheduleSample<M> {
    fn lerp(&self, o: &Self, f: f64) -> Self {
        let g = 1.0 - f;
        Self {
            y: lerp3(&self.y, &o.y, f),
            z: lerp3(&self.z, &o.z, f),
            eta2: lerp3(&self.eta2, &o.eta2, f),
            m: lerp3(&self.m, &o.m, f),
            n: lerp3(&self.n, &o.n, f),
            k: lerp3(&self.k, &o.k, f),
            lambda: self.lambda * g + o.lambda * f,
            p: self.p * g + o.p * f,
            gain_inv: self.gain_inv * g + o.gain_inv * f,
            kappa: lerp3(&self.kappa, &o.kappa, f),
        }
    }

    /// The deviations of the momentum chart and their first rates at the state (q, v) with the
    /// tip measurement y, by the nominal `model` (`docs/funnel-feedback.md` §4): δz' = C v −
    /// z_ref', δη2' = η2'(q, v) − η2_ref', δy' = h'(q) v − y_ref'. The second rates are left
    /// zero (the law fills them from its observer). With them [`Self::new_output`] gives χ and
    /// its rate χ', a function of the state alone: no input, no multiplier.
    ///
    /// # Allocation
    /// None.
    pub fn deviation<const N: usize, const L: usize>(
        &self,
        model: &impl Model<N, L, M>,
        coords: &InternalCoordinates<N, 1>,
        q: &Vector<N>,
        v: &Vector<N>,
        y: &Vector<M>,
    ) -> ChartDeviation<M> {
        self.deviation_from(&StateTerms::of(model, q, v), coords, q, v, y)
    }

    /// [`Self::deviation`] from the model's terms at (q, v), evaluated once by the caller.
    ///
    /// # Allocation
    /// None.
    pub fn deviation_from<const N: usize, const L: usize>(
        &self,
        terms: &StateTerms<N, L, M>,
        coords: &InternalCoordinates<N, 1>,
        q: &Vector<N>,
        v: &Vector<N>,
        y: &Vector<M>,
    ) -> ChartDeviation<M> {
        let eta1 = coords.position_level(q);
        let eta2 = coords.momentum_level(&terms.mass, v);
        let deta1 = coords.position * v;
        let deta2 = coords.momentum_rate(&terms.mass_rate_times_v, &terms.forces);
        ChartDeviation {
            z: [eta1[0] - self.z[0], deta1[0] - self.z[1], 0.0],
            eta2: [eta2[0] - self.eta2[0], deta2[0] - self.eta2[1], 0.0],
            y: [
                y - self.y[0],
                terms.output_jacobian * v - self.y[1],
                Vector::<M>::zeros(),
            ],
        }
    }

    /// χ, χ', χ'' from the deviations of the momentum chart and their rates: `dev` holds
    /// (δz, δz', δz''), (δη2, δη2', δη2'') and (δy, δy', δy'') (`docs/funnel-feedback.md` §4,
    /// Leibniz rule on χ = m δz + n δη2 + kᵀ δy).
    ///
    /// # Allocation
    /// None.
    pub fn new_output(&self, dev: &ChartDeviation<M>) -> [f64; 3] {
        let (z, e, y) = (&dev.z, &dev.eta2, &dev.y);
        let (m, n, k) = (&self.m, &self.n, &self.k);
        [
            m[0] * z[0] + n[0] * e[0] + k[0].dot(&y[0]),
            m[1] * z[0]
                + m[0] * z[1]
                + n[1] * e[0]
                + n[0] * e[1]
                + k[1].dot(&y[0])
                + k[0].dot(&y[1]),
            m[2] * z[0]
                + 2.0 * m[1] * z[1]
                + m[0] * z[2]
                + n[2] * e[0]
                + 2.0 * n[1] * e[1]
                + n[0] * e[2]
                + k[2].dot(&y[0])
                + 2.0 * k[1].dot(&y[1])
                + k[0].dot(&y[2]),
        ]
    }
}

impl<const M: usize> ScheduleSample<M> {
    /// The sample with an online bias b(t) of k along κ (`b` = (b, b′, b″)): k, k′, k″ get
    /// b κ and its rates, p gets b (κ′ − λκ) + b′ κ, and the inverse gain follows p.
    ///
    /// # Allocation
    /// None.
    pub fn apply_bias(&mut self, b: [f64; 3], directions: &Matrix<M, M>) {
        if b == [0.0; 3] {
            return;
        }
        let kp = &self.kappa;
        self.k[0] += kp[0] * b[0];
        self.k[1] += kp[0] * b[1] + kp[1] * b[0];
        self.k[2] += kp[0] * b[2] + kp[1] * (2.0 * b[1]) + kp[2] * b[0];
        let mut a0 = *directions;
        a0.set_row(M - 1, &self.p.transpose());
        self.p += (kp[1] - kp[0] * self.lambda) * b[0] + kp[0] * b[1];
        let mut a = *directions;
        a.set_row(M - 1, &self.p.transpose());
        if let Some(a_inv) = a.try_inverse() {
            self.gain_inv = self.gain_inv * a0 * a_inv;
        }
    }
}

/// Deviations from the reference in the momentum chart with their first two rates, at one
/// measured state (`docs/funnel-feedback.md` §4 says which are measured and which computed).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ChartDeviation<const M: usize> {
    /// δz, δz', δz''.
    pub z: [f64; 3],
    /// δη2, δη2', δη2''.
    pub eta2: [f64; 3],
    /// δy, δy', δy''.
    pub y: [Vector<M>; 3],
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
        "t = {t} s: the internal dynamics have no real unstable eigenvalue (trace {trace:.4}, \
         determinant {determinant:.4} of the momentum-chart matrix F); use law = \
         \"minimum-phase\" if they are stable"
    )]
    NoUnstableMode {
        /// Reference time (s).
        t: f64,
        /// tr F (1/s).
        trace: f64,
        /// det F (1/s²).
        determinant: f64,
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
    /// The new output's bias b is too large: b λ ≥ 1 somewhere, where the bias would cancel or
    /// reverse p (`docs/funnel-feedback.md` §3b).
    #[error(
        "t = {t} s: control.new_output_bias = {bias} makes bias * lambda = {product:.3} >= 1 \
         (lambda = {lambda:.3} 1/s, the unstable mode's rate); allowed: bias < 1/max lambda"
    )]
    BiasTooLarge {
        /// Reference time (s).
        t: f64,
        /// The bias b.
        bias: f64,
        /// λ there (1/s).
        lambda: f64,
        /// b λ.
        product: f64,
    },
    /// The dynamics could not be evaluated at a reference state.
    #[error("t = {t} s: {source}")]
    Dynamics {
        /// Reference time (s).
        t: f64,
        /// What failed.
        source: DynamicsError,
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

/// A value and its first two rates on the grid, by central differences.
fn with_rates<T>(values: Vec<T>, period: f64) -> Vec<[T; 3]>
where
    T: Copy + std::ops::Sub<Output = T> + std::ops::Mul<f64, Output = T>,
{
    let d = derivative(&values, period);
    let dd = derivative(&d, period);
    (0..values.len())
        .map(|i| [values[i], d[i], dd[i]])
        .collect()
}

/// Step of the central differences of the momentum-chart linearization (per unit of z, η2, y,
/// y'): the maps are affine (z') and quadratic (η2') in (η2, y'), so the difference is exact
/// there up to round-off.
const LINEARIZATION_STEP: f64 = 1e-6;

/// The momentum-chart linearization δx' = F δx + G δy + H δy' at one reference row.
struct Linearization<const M: usize> {
    f: Matrix<2, 2>,
    g: Matrix<2, M>,
    h: Matrix<2, M>,
}

fn linearize<Mdl, const N: usize, const L: usize, const M: usize, const E: usize>(
    zd: &ZeroDynamics<'_, Mdl, N, L, M, 1>,
    s: &TableSample<N, M, E>,
    eta: [f64; 2],
) -> Result<Linearization<M>, InternalError>
where
    Mdl: Model<N, L, M>,
{
    let rate = |y: &Vector<M>, dy: &Vector<M>, x: [f64; 2]| -> Result<Vector<2>, InternalError> {
        let (q, v) = zd.coords.recover(
            zd.model,
            y,
            dy,
            (&Vector::<1>::new(x[0]), &Vector::<1>::new(x[1])),
            &s.q,
        )?;
        let (dz, deta) = zd.coords.eta_rates(zd.model, &q, &v);
        Ok(Vector::<2>::new(dz[0], deta[0]))
    };
    let h = LINEARIZATION_STEP;
    let mut f = Matrix::<2, 2>::zeros();
    for j in 0..2 {
        let (mut xp, mut xm) = (eta, eta);
        xp[j] += h;
        xm[j] -= h;
        f.set_column(
            j,
            &((rate(&s.y, &s.dy, xp)? - rate(&s.y, &s.dy, xm)?) / (2.0 * h)),
        );
    }
    let mut g = Matrix::<2, M>::zeros();
    let mut hh = Matrix::<2, M>::zeros();
    for j in 0..M {
        let (mut yp, mut ym) = (s.y, s.y);
        yp[j] += h;
        ym[j] -= h;
        g.set_column(
            j,
            &((rate(&yp, &s.dy, eta)? - rate(&ym, &s.dy, eta)?) / (2.0 * h)),
        );
        let (mut dp, mut dm) = (s.dy, s.dy);
        dp[j] += h;
        dm[j] -= h;
        hh.set_column(
            j,
            &((rate(&s.y, &dp, eta)? - rate(&s.y, &dm, eta)?) / (2.0 * h)),
        );
    }
    Ok(Linearization { f, g, h: hh })
}

/// The free choice of the new output (`docs/funnel-feedback.md` §3b): a bias of the δy weight
/// along the direction d̂ that the zero dynamics leave free (the unit vector orthogonal to the
/// c_j, the mean direction of p). A model error puts a δy′ term into χ′ on the true plant,
/// whose sign against p decides on which side a fast zero of the new output lies; the bias
/// shifts that term by the same amount for every plant, so a box of plants on both sides of
/// the nominal one can be moved to the left half plane, at the price of a smaller p.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct NewOutputDesign {
    /// b (dimensionless, ≥ 0): k gets b (p₀ᵀd̂) d̂ added, p₀ the unbiased design's p, so that
    /// χ′ = λχ + pᵀδy + b (p₀ᵀd̂) d̂ᵀδy′ with p = p₀ − b λ (p₀ᵀd̂) d̂ + (rate of the bias); the
    /// fast zero on the nominal plant is at about −(1 − λ b)/b. 0 (the default): the design of
    /// §3. Setup refuses b λ ≥ 1.
    pub bias: f64,
}

impl NewOutputDesign {
    /// The design a scenario asks for: `[control] new_output_bias`.
    pub fn of(control: &funnelrt_shared::scenario::ControlSpec) -> Self {
        Self {
            bias: control.new_output_bias,
        }
    }
}

/// One reference row in the momentum chart: (z, z′, z″), (η2, η2′, η2″), the linearization
/// and the high-frequency gain there.
struct ReferenceRow<const M: usize> {
    z: [f64; 3],
    eta2: [f64; 3],
    lin: Linearization<M>,
    gain: Matrix<M, M>,
}

/// Phase 1: the reference in the momentum chart at every row, its rates by the model, the
/// linearization and the gain; with the ranges [min, max] of the frozen unstable and stable
/// eigenvalues (an error where a row has no real unstable mode).
#[allow(clippy::type_complexity)]
fn reference_rows<Mdl, const N: usize, const L: usize, const M: usize, const E: usize>(
    zd: &ZeroDynamics<'_, Mdl, N, L, M, 1>,
    table: &[TableSample<N, M, E>],
) -> Result<(Vec<ReferenceRow<M>>, [f64; 2], [f64; 2]), ScheduleError>
where
    Mdl: Model<N, L, M>,
{
    let coords = &zd.coords;
    let mut rows = Vec::with_capacity(table.len());
    let mut frozen_unstable = [f64::INFINITY, f64::NEG_INFINITY];
    let mut frozen_stable = [f64::INFINITY, f64::NEG_INFINITY];
    for s in table {
        let internal = |source| ScheduleError::Internal { t: s.t, source };
        let dynamics = AffineDynamics::evaluate(zd.model, &s.q, &s.v, &Vector::<N>::zeros())
            .map_err(|source| ScheduleError::Dynamics { t: s.t, source })?;
        let u = dynamics.servo_input(&s.ddy).ok_or_else(|| {
            internal(InternalError::GainSingular {
                condition: crate::internal::condition_number(&dynamics.gain),
            })
        })?;
        let accel = dynamics.acceleration(&u);
        let (eta1, eta2) = coords.eta(zd.model, &s.q, &s.v);
        let (_, deta2) = coords.eta_rates(zd.model, &s.q, &s.v);
        let ddeta2 = coords.momentum_rate_derivative(zd.model, &s.q, &s.v, &accel);
        let z = [
            eta1[0],
            (coords.position * s.v)[0],
            (coords.position * accel)[0],
        ];
        let lin = linearize(zd, s, [eta1[0], eta2[0]]).map_err(internal)?;
        let f = &lin.f;
        let (trace, determinant) = (f.trace(), f.determinant());
        let disc = 0.25 * trace * trace - determinant;
        let root = disc.max(0.0).sqrt();
        let lambda_u = 0.5 * trace + root;
        if !(disc > 0.0 && lambda_u > 0.0) {
            return Err(ScheduleError::NoUnstableMode {
                t: s.t,
                trace,
                determinant,
            });
        }
        frozen_unstable = [
            frozen_unstable[0].min(lambda_u),
            frozen_unstable[1].max(lambda_u),
        ];
        frozen_stable = [
            frozen_stable[0].min(lambda_u - 2.0 * root),
            frozen_stable[1].max(lambda_u - 2.0 * root),
        ];
        rows.push(ReferenceRow {
            z,
            eta2: [eta2[0], deta2[0], ddeta2[0]],
            lin,
            gain: dynamics.gain,
        });
    }
    Ok((rows, frozen_unstable, frozen_stable))
}

/// Phase 2: the Riccati equation r′ = F12 r² + (F22 − F11) r − F21 backward from the frozen
/// unstable root r = (λ_u − F22)/F12 at the last row (stable backward: its linearization
/// 2 F12 r + F22 − F11 = λ_u − λ_s > 0 forward). RK4, coefficients linear between rows.
fn riccati_backward<const M: usize>(rows: &[ReferenceRow<M>], period: f64) -> Vec<f64> {
    let n_rows = rows.len();
    let coef = |r: &ReferenceRow<M>| {
        let f = &r.lin.f;
        [f[(0, 1)], f[(1, 1)] - f[(0, 0)], -f[(1, 0)]]
    };
    let rhs = |x: f64, c: [f64; 3]| c[0] * x * x + c[1] * x + c[2];
    let mut r = vec![0.0; n_rows];
    let last = &rows[n_rows - 1].lin.f;
    let (tr, det) = (last.trace(), last.determinant());
    let lambda_end = 0.5 * tr + (0.25 * tr * tr - det).sqrt();
    r[n_rows - 1] = (lambda_end - last[(1, 1)]) / last[(0, 1)];
    for i in (1..n_rows).rev() {
        let (hi, lo) = (coef(&rows[i]), coef(&rows[i - 1]));
        let mid = [0, 1, 2].map(|j| 0.5 * (hi[j] + lo[j]));
        let dt = -period;
        let x = r[i];
        let k1 = rhs(x, hi);
        let k2 = rhs(x + 0.5 * dt * k1, mid);
        let k3 = rhs(x + 0.5 * dt * k2, mid);
        let k4 = rhs(x + dt * k3, lo);
        r[i - 1] = x + dt / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
    }
    r
}

/// Phase 3: the new output's weights at every row, each with its first two rates (central
/// differences), and λ, p of χ′ = λχ + pᵀδy.
struct Weights<const M: usize> {
    m: Vec<[f64; 3]>,
    n: Vec<[f64; 3]>,
    k: Vec<[Vector<M>; 3]>,
    lambda: Vec<f64>,
    p: Vec<Vector<M>>,
}

impl<const M: usize> Weights<M> {
    /// m = n r, n = F12, k = −Hᵀ(m, n); λ; p.
    fn of(rows: &[ReferenceRow<M>], r: &[f64], period: f64) -> Self {
        let n_rows = rows.len();
        let n = with_rates(rows.iter().map(|r| r.lin.f[(0, 1)]).collect(), period);
        let m = with_rates((0..n_rows).map(|i| n[i][0] * r[i]).collect(), period);
        let k = with_rates(
            (0..n_rows)
                .map(|i| {
                    let h = &rows[i].lin.h;
                    -(h.row(0).transpose() * m[i][0] + h.row(1).transpose() * n[i][0])
                })
                .collect::<Vec<Vector<M>>>(),
            period,
        );
        let lambda: Vec<f64> = (0..n_rows)
            .map(|i| {
                let f = &rows[i].lin.f;
                n[i][1] / n[i][0] + f[(0, 1)] * r[i] + f[(1, 1)]
            })
            .collect();
        let mut weights = Self {
            m,
            n,
            k,
            lambda,
            p: Vec::new(),
        };
        weights.p = weights.p_of(rows);
        weights
    }

    /// p = Gᵀ(m, n) + k′ − λk at every row.
    fn p_of(&self, rows: &[ReferenceRow<M>]) -> Vec<Vector<M>> {
        (0..rows.len())
            .map(|i| {
                let g = &rows[i].lin.g;
                g.row(0).transpose() * self.m[i][0]
                    + g.row(1).transpose() * self.n[i][0]
                    + self.k[i][1]
                    - self.k[i][0] * self.lambda[i]
            })
            .collect()
    }

    /// Phase 4b: the design's bias `bias` of k along the free direction d̂ of `directions`
    /// (§3b), then p again; refused where bias·λ ≥ 1.
    fn bias<const N: usize, const E: usize>(
        &mut self,
        rows: &[ReferenceRow<M>],
        table: &[TableSample<N, M, E>],
        directions: &Matrix<M, M>,
        bias: f64,
        period: f64,
    ) -> Result<(), ScheduleError> {
        if let Some(i) = (0..rows.len()).find(|&i| bias * self.lambda[i] >= 1.0) {
            return Err(ScheduleError::BiasTooLarge {
                t: table[i].t,
                bias,
                lambda: self.lambda[i],
                product: bias * self.lambda[i],
            });
        }
        let free = free_of(directions);
        self.k = with_rates(
            (0..rows.len())
                .map(|i| self.k[i][0] + free * (bias * self.p[i].dot(&free)))
                .collect::<Vec<Vector<M>>>(),
            period,
        );
        self.p = self.p_of(rows);
        Ok(())
    }
}

impl<const M: usize> NewOutputSchedule<M> {
    /// Builds the schedule along the reference rows `table` (uniform grid of `period` from
    /// `t0`) for the internal dynamics `zd` (one internal degree of freedom), nominal design.
    pub fn build<Mdl, const N: usize, const L: usize, const E: usize>(
        zd: &ZeroDynamics<'_, Mdl, N, L, M, 1>,
        table: &[TableSample<N, M, E>],
        period: f64,
    ) -> Result<Self, ScheduleError>
    where
        Mdl: Model<N, L, M>,
    {
        Self::build_designed(zd, table, period, &NewOutputDesign::default())
    }

    /// [`Self::build`] with the free choices of `design`. Five phases (docs/funnel-feedback.md
    /// §3–§4): the reference rows in the momentum chart, the Riccati solution r backward,
    /// the weights (m, n, k), λ and p, the design's bias, the samples with the recovery factor.
    pub fn build_designed<Mdl, const N: usize, const L: usize, const E: usize>(
        zd: &ZeroDynamics<'_, Mdl, N, L, M, 1>,
        table: &[TableSample<N, M, E>],
        period: f64,
        design: &NewOutputDesign,
    ) -> Result<Self, ScheduleError>
    where
        Mdl: Model<N, L, M>,
    {
        let n_rows = table.len();
        if n_rows < 3 {
            return Err(ScheduleError::TooShort(n_rows));
        }
        let (rows, frozen_unstable, frozen_stable) = reference_rows(zd, table)?;
        let r = riccati_backward(&rows, period);
        let mut weights = Weights::of(&rows, &r, period);
        // 4. Directions of the other new outputs: orthonormal complement of the mean p̂.
        let directions = complement_of_mean(&weights.p);
        let free = free_of(&directions);
        let kappa = with_rates(
            weights
                .p
                .iter()
                .map(|p| free * p.dot(&free))
                .collect::<Vec<Vector<M>>>(),
            period,
        );
        if design.bias != 0.0 {
            weights.bias(&rows, table, &directions, design.bias, period)?;
        }
        // 5. Recovery factor and inverse gain of the new output.
        let mut samples = Vec::with_capacity(n_rows);
        let mut recovery: f64 = 0.0;
        let mut p_min = f64::INFINITY;
        let mut lambda_max = f64::NEG_INFINITY;
        for (i, s) in table.iter().enumerate() {
            let p = weights.p[i];
            let p_norm = p.norm();
            let degenerate = ScheduleError::Degenerate { t: s.t, p_norm };
            if !(p_norm > 0.0 && p_norm.is_finite()) {
                return Err(degenerate);
            }
            let mut a = directions;
            a.set_row(M - 1, &(p / p_norm).transpose());
            let a_inv = solve(&a, &Matrix::<M, M>::identity()).ok_or(degenerate.clone())?;
            recovery = recovery.max(a_inv.norm());
            a.set_row(M - 1, &p.transpose());
            let gain_inv =
                solve(&(a * rows[i].gain), &Matrix::<M, M>::identity()).ok_or(degenerate)?;
            p_min = p_min.min(p_norm);
            lambda_max = lambda_max.max(weights.lambda[i]);
            samples.push(ScheduleSample {
                y: [s.y, s.dy, s.ddy],
                z: rows[i].z,
                eta2: rows[i].eta2,
                m: weights.m[i],
                n: weights.n[i],
                k: weights.k[i],
                lambda: weights.lambda[i],
                p,
                gain_inv,
                kappa: kappa[i],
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

    /// The schedule as the law sees it with a constant adaptive bias `b` (b′ = b″ = 0): every
    /// sample through [`ScheduleSample::apply_bias`], p_min and the Frobenius recovery factor
    /// recomputed. For the coverage check of the bias's range (`docs/funnel-feedback.md` §3b).
    /// Setup only (allocates).
    pub fn with_constant_bias(&self, b: f64) -> Self {
        let mut out = self.clone();
        for s in &mut out.samples {
            s.apply_bias([b, 0.0, 0.0], &self.directions);
        }
        out.p_min = out
            .samples
            .iter()
            .map(|s| s.p.norm())
            .fold(f64::INFINITY, f64::min);
        out.recovery = out
            .samples
            .iter()
            .filter_map(|s| {
                let mut a = self.directions;
                a.set_row(M - 1, &(s.p / s.p.norm()).transpose());
                a.try_inverse().map(|inv| inv.norm())
            })
            .fold(0.0, f64::max);
        out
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

/// The unit vector orthogonal to rows 0..M−2 of `directions` (the free direction of the zero
/// dynamics), sign as it comes from the Gram–Schmidt of the unit vectors.
fn free_of<const M: usize>(directions: &Matrix<M, M>) -> Vector<M> {
    let mut best = Vector::<M>::zeros();
    for j in 0..M {
        let mut v = Vector::<M>::zeros();
        v[j] = 1.0;
        for r in 0..M - 1 {
            let c = directions.row(r).transpose();
            v -= c * c.dot(&v);
        }
        if v.norm() > best.norm() {
            best = v;
        }
    }
    best.normalize()
}

/// Rows 0..M−1: an orthonormal basis of the complement of the mean direction of the p's (signs
/// aligned with the middle one); the last row zero.
fn complement_of_mean<const M: usize>(p: &[Vector<M>]) -> Matrix<M, M> {
    let first = p[p.len() / 2];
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
    directions
}
