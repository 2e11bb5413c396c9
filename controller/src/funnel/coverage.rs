//! Which plants the non-minimum-phase law's guarantee covers (`docs/funnel-feedback.md` §5b):
//! the TRUE plant linearized along the nominal reference, seen through the law's new output.
//!
//! The theorem of §5b needs, besides the chain conditions of the lemma, three properties of the
//! plant the law actually drives, none of which holds automatically under model error:
//! - (H1) the zero dynamics of the new output ỹ = (c_jᵀδy, χ) — built from the NOMINAL model —
//!   are stable on the TRUE plant;
//! - (H2) the true high-frequency gain of ỹ has the nominal sign: the symmetric part of
//!   Γ̃_true Γ̃⁻¹ is positive definite;
//! - (H3) the drift the model error puts on the top level at the reference state is within the
//!   top level's sampled authority at that time (the gain k(t) of `docs/funnel-feedback.md` §4).
//!
//! Setup estimates all three at the rows of the reference (frozen time, linearization by
//! central differences in the chart x = (y, η1, y′, η2) of the true model, where u enters only
//! through y″) and calls the plant covered only when every one holds with its margin. The
//! estimate is conservative by construction of its margins, not a proof: frozen-time
//! eigenvalues of a slowly varying system, a linearization at the reference state.
//! Setup only (allocates).

use nalgebra::{DMatrix, DVector};

use funnelrt_shared::model::dynamics::AffineDynamics;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::scenario::{Disturbance, Scenario};
use funnelrt_shared::table::{FeedforwardTable, TableSample};

use crate::internal::{InternalCoordinates, ZeroDynamics};

use funnelrt_shared::funnel::ExponentialFunnel;

use super::bias_range::BiasRange;
use super::certificate::{LevelBounds, SampledCriterion, funnel_growth_rate};
use super::gain::{chain_gain, chain_gain_slope};
use super::non_minimum_phase::{ChainDesign, ChainSizingError, TOP_LEVEL_RANGE};
use super::schedule::{NewOutputDesign, NewOutputSchedule, ScheduleSample};
use super::setup::{InternalModel, RateFreeSetup};
use super::top_level::Coupling;

/// Relative central-difference step of the linearization (per unit of each coordinate's scale).
const STEP: f64 = 1e-6;

/// The true plant at one reference row, linearized in x = (y, η1, y′, η2) with w = δy″ as the
/// input (u enters only through y″ = b + S u): δη′ = P δη + Q δy + R δy′.
#[derive(Clone, Debug, PartialEq)]
struct InternalLinearization {
    /// ∂η′/∂η (2K × 2K).
    pub p: DMatrix<f64>,
    /// ∂η′/∂y (2K × M).
    pub q: DMatrix<f64>,
    /// ∂η′/∂y′ (2K × M).
    pub r: DMatrix<f64>,
}

/// A linear form of the state: aᵀδy + bᵀδy′ + γᵀδη.
#[derive(Clone, Debug, PartialEq)]
struct LinearForm {
    /// Coefficients of δy.
    pub a: DVector<f64>,
    /// Coefficients of δy′.
    pub b: DVector<f64>,
    /// Coefficients of δη = (δη1, δη2).
    pub gamma: DVector<f64>,
}

impl LinearForm {
    /// The form of the time derivative along the linearization, at frozen time; the coefficient
    /// of w = δy″ in that derivative is `self.b`.
    fn derivative_frozen(&self, lin: &InternalLinearization) -> Self {
        Self {
            a: lin.q.transpose() * &self.gamma,
            b: &self.a + lin.r.transpose() * &self.gamma,
            gamma: lin.p.transpose() * &self.gamma,
        }
    }
}

/// The chart x = (y, η1, y′, η2) of `model` around a reference row: the state (q, v) at x.
struct Chart<'a, Mo, const N: usize> {
    model: &'a Mo,
    coords: InternalCoordinates<N, 1>,
    q_guess: Vector<N>,
}

impl<Mo, const N: usize> Chart<'_, Mo, N> {
    /// The state (q, v) at x, as `InternalCoordinates::recover` from the chart's guess.
    fn state<const L: usize, const M: usize>(
        &self,
        x: &DVector<f64>,
    ) -> Option<(Vector<N>, Vector<N>)>
    where
        Mo: Model<N, L, M>,
    {
        let configuration = self.configuration::<L, M>(x)?;
        self.velocity::<L, M>(x, configuration)
    }

    /// The configuration at x (q and the chart Jacobian of the Newton solve) from the chart's
    /// guess.
    fn configuration<const L: usize, const M: usize>(
        &self,
        x: &DVector<f64>,
    ) -> Option<(Vector<N>, Matrix<N, N>)>
    where
        Mo: Model<N, L, M>,
    {
        let y = Vector::<M>::from_iterator(x.rows(0, M).iter().copied());
        let eta1 = Vector::<1>::new(x[M]);
        self.coords
            .recover_configuration(self.model, &y, &eta1, &self.q_guess)
            .ok()
    }

    /// The state at x whose (y, η1) part has the configuration `(q, jac)`
    /// ([`Self::configuration`]): the velocity solved at it.
    fn velocity<const L: usize, const M: usize>(
        &self,
        x: &DVector<f64>,
        (q, jac): (Vector<N>, Matrix<N, N>),
    ) -> Option<(Vector<N>, Vector<N>)>
    where
        Mo: Model<N, L, M>,
    {
        let dy = Vector::<M>::from_iterator(x.rows(M + 1, M).iter().copied());
        let eta2 = Vector::<1>::new(x[2 * M + 1]);
        let v = self
            .coords
            .recover_velocity(self.model, &q, jac, &dy, &eta2)
            .ok()?;
        Some((q, v))
    }

    fn point<const L: usize, const M: usize>(&self, q: &Vector<N>, v: &Vector<N>) -> DVector<f64>
    where
        Mo: Model<N, L, M>,
    {
        let mut y = Vector::<M>::zeros();
        let mut hj = Matrix::<M, N>::zeros();
        self.model.output(q, &mut y);
        self.model.output_jacobian(q, &mut hj);
        let (eta1, eta2) = self.coords.eta(self.model, q, v);
        let dy = hj * v;
        let mut x = DVector::<f64>::zeros(2 * M + 2);
        x.rows_mut(0, M).copy_from_slice(y.as_slice());
        x[M] = eta1[0];
        x.rows_mut(M + 1, M).copy_from_slice(dy.as_slice());
        x[2 * M + 1] = eta2[0];
        x
    }

    /// Scale of each coordinate for the difference steps: 1 for y, η1, y′ and the momentum of a
    /// unit internal rate for η2.
    fn scales<const L: usize, const M: usize>(&self, q: &Vector<N>) -> DVector<f64>
    where
        Mo: Model<N, L, M>,
    {
        let mut mass = Matrix::<N, N>::zeros();
        self.model.mass_matrix(q, &mut mass);
        let inertia = (self.coords.momentum * mass * self.coords.momentum.transpose())[0];
        let mut s = DVector::<f64>::from_element(2 * M + 2, 1.0);
        s[2 * M + 1] = inertia.abs().max(1e-12);
        s
    }
}

/// Central-difference Jacobian of `f` at `x` with per-coordinate steps `STEP · scale`.
fn jacobian(
    x: &DVector<f64>,
    scales: &DVector<f64>,
    rows: usize,
    f: impl Fn(&DVector<f64>) -> Option<DVector<f64>>,
) -> Option<DMatrix<f64>> {
    let mut jac = DMatrix::<f64>::zeros(rows, x.len());
    for i in 0..x.len() {
        let h = STEP * scales[i];
        let (mut xp, mut xm) = (x.clone(), x.clone());
        xp[i] += h;
        xm[i] -= h;
        let d = (f(&xp)? - f(&xm)?) / (2.0 * h);
        jac.set_column(i, &d);
    }
    Some(jac)
}

/// A unit vector orthogonal to the rows `c` (the directions of the other new outputs): along
/// it δy is free when c_jᵀδy ≡ 0.
fn free_direction<const M: usize>(c: &[Vector<M>]) -> DVector<f64> {
    let mut basis: Vec<DVector<f64>> = Vec::new();
    for cj in c {
        let mut v = DVector::from_column_slice(cj.as_slice());
        for b in &basis {
            v -= b * b.dot(&v);
        }
        let n = v.norm();
        if n > 1e-12 {
            basis.push(v / n);
        }
    }
    (0..M)
        .map(|i| {
            let mut v = DVector::<f64>::zeros(M);
            v[i] = 1.0;
            for b in &basis {
                v -= b * b.dot(&v);
            }
            v
        })
        .max_by(|x, y| x.norm().total_cmp(&y.norm()))
        .map(|v| {
            let n = v.norm();
            v / n
        })
        .expect("M ≥ 1")
}

/// The numerator coefficients (ascending powers of s) of H (sI − F)⁻¹ G, by the
/// Faddeev–LeVerrier recursion adj(sI − F) = Σ_k M_k s^{n−k}.
fn transfer_numerator(f: &DMatrix<f64>, g: &DVector<f64>, h: &DVector<f64>) -> Vec<f64> {
    let n = f.nrows();
    let id = DMatrix::<f64>::identity(n, n);
    let mut mk = DMatrix::<f64>::zeros(n, n);
    let mut c = 1.0; // c_{n−k+1}, starting with the leading 1
    let mut num = vec![0.0; n];
    for k in 1..=n {
        mk = f * &mk + &id * c;
        num[n - k] = h.dot(&(&mk * g));
        c = -(f * &mk).trace() / k as f64;
    }
    num
}

/// Roots of Σ c_i s^i (ascending), with `scale` the expected magnitude of the roots: computed
/// as reciprocals of the roots of the reversed polynomial in μ = scale/s, so that roots far
/// beyond `scale` (a vanishing leading coefficient) come out as μ ≈ 0, not as overflow.
/// A root at s = 0 (c_0 = 0) is returned as 0.
fn polynomial_roots(c: &[f64], scale: f64) -> Vec<nalgebra::Complex<f64>> {
    // Σ c_i scale^i ŝ^i with ŝ = s/scale; reversed: Σ c_i scale^i μ^{n−1−i}.
    let scaled: Vec<f64> = c
        .iter()
        .enumerate()
        .map(|(i, ci)| ci * scale.powi(i as i32))
        .collect();
    let big = scaled.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    if big == 0.0 {
        return Vec::new();
    }
    let lead = scaled[0]; // the leading coefficient of the reversed polynomial
    if lead.abs() <= 1e-14 * big {
        let mut rest = polynomial_roots(&c[1..], scale);
        rest.push(nalgebra::Complex::new(0.0, 0.0));
        return rest;
    }
    let deg = scaled.len() - 1;
    if deg == 0 {
        return Vec::new();
    }
    // Monic reversed polynomial μ^deg + Σ_{j<deg} (scaled[deg − j]/lead) μ^j.
    let mut companion = DMatrix::<f64>::zeros(deg, deg);
    for j in 0..deg {
        companion[(0, j)] = -scaled[j + 1] / lead;
    }
    for i in 1..deg {
        companion[(i, i - 1)] = 1.0;
    }
    companion
        .complex_eigenvalues()
        .iter()
        .map(|mu| {
            if mu.norm() <= 1e-300 {
                nalgebra::Complex::new(f64::INFINITY, 0.0)
            } else {
                nalgebra::Complex::new(scale, 0.0) / mu
            }
        })
        .collect()
}

/// What the linearized true plant says at one reference row.
#[derive(Clone, Debug, PartialEq)]
pub struct RowCheck {
    /// Reference time (s).
    pub t: f64,
    /// Zeros of the new output on the true plant (frozen time, 1/s): the eigenvalues of its zero
    /// dynamics. Nominally one, the stable internal mode; a model error that lowers the new
    /// output's relative degree adds zeros far out, of either sign.
    pub zeros: Vec<nalgebra::Complex<f64>>,
    /// Smallest eigenvalue of the symmetric part of D Γ̃_true Γ̃⁻¹ D⁻¹, D the chains' level
    /// scaling (1 for the nominal plant): the true top levels are driven with the right sign
    /// and this fraction of the nominal authority.
    pub gain_ratio: f64,
    /// Bounds of D Γ̃_true Γ̃⁻¹ D⁻¹ itself, the coupling of the top levels: its row dominance
    /// must be positive for the top levels' box to be invariant (`docs/funnel-feedback.md`
    /// §10; the symmetric part of (H2) is not enough for per-chain gains).
    pub coupling: Coupling,
    /// The drift the feedforward's output-acceleration error b_true + S_true u_ff − y_ref″
    /// (with the plant's disturbances) puts on the top levels at the reference state, in units of the top level (per unit of
    /// the scaled time) per unit of the row's gain share k(t)/k: max of ϕχ|p_trueᵀ Δÿ|/ω³ and
    /// ϕc|c_jᵀ Δÿ|/ω², divided by k(t)/k, so that it compares with ½ k A(ē_top) at every row.
    pub top_drift: f64,
    /// The same drift without the feedforward (fb alone: the top levels carry the whole input),
    /// a_true (b_true − y_ref″) in the same units (`docs/funnel-feedback.md` §10, the sampled
    /// box of fb).
    pub feedback_drift: f64,
    /// The residual floor of the y error, R |r|/|p| per unit ρ_y (`docs/funnel-feedback.md`
    /// (5.2)): r = γᵀ(η′_true − η′_ref) the rate of χ the model error produces at the reference
    /// state, R the design's recovery factor ‖[c_jᵀ; p̂ᵀ]⁻¹‖₂.
    pub residual_floor: f64,
}

/// The true plant and the law's new output linearized at one reference row.
struct RowLinearization<const M: usize> {
    t: f64,
    lin: InternalLinearization,
    form: LinearForm,
    gain: Matrix<M, M>,
    y_acc: DVector<f64>,
    y_acc_without_feedforward: DVector<f64>,
    chi_residual: f64,
}

/// Linearizes at the reference row `rows[1]` (its neighbours, `spacing` apart, give the
/// reference's rate in the true chart) for the law's new output `chi(sample, q, v, y)`, the χ the law computes from a measured state.
fn linearize_row<Mo, const N: usize, const L: usize, const M: usize>(
    plant: &Mo,
    coords: InternalCoordinates<N, 1>,
    rows: [&TableSample<N, M, 2>; 3],
    spacing: f64,
    sample: &ScheduleSample<M>,
    f_ext: &Vector<N>,
    chi: &impl Fn(&ScheduleSample<M>, &Vector<N>, &Vector<N>, &Vector<M>) -> f64,
) -> Option<RowLinearization<M>>
where
    Mo: Model<N, L, M>,
{
    let row = rows[1];
    let chart = Chart {
        model: plant,
        coords,
        q_guess: row.q,
    };
    // The reference in the true chart: y, y′ of the reference, η of the reference state
    // measured with the true model.
    let reference_point = |r: &TableSample<N, M, 2>| {
        let mut x = chart.point::<L, M>(&r.q, &r.v);
        x.rows_mut(0, M).copy_from_slice(r.y.as_slice());
        x.rows_mut(M + 1, M).copy_from_slice(r.dy.as_slice());
        x
    };
    let x0 = reference_point(row);
    let x_rate = (reference_point(rows[2]) - reference_point(rows[0])) / (2.0 * spacing);
    // The configuration at x0; a difference step in (y′, η2) keeps (y, η1) and so this
    // configuration (the same Newton solve from the same guess), and only the velocity is
    // solved again.
    let configuration = chart.configuration::<L, M>(&x0)?;
    // The other difference points are a difference step away from x0: their Newton solves
    // start at x0's configuration (one or two iterations) rather than at the reference row's.
    let near = Chart {
        model: plant,
        coords,
        q_guess: configuration.0,
    };
    let state = |x: &DVector<f64>| {
        if x.rows(0, M + 1) == x0.rows(0, M + 1) {
            chart.velocity::<L, M>(x, configuration)
        } else {
            near.state::<L, M>(x)
        }
    };
    let (q0, v0) = state(&x0)?;
    let scales = chart.scales::<L, M>(&q0);
    // The internal rates on the true plant include the disturbances' generalized forces on
    // every coordinate: η2′ = N (Ṁ v + f + f_ext) (the unactuated ones enter only here). The
    // law's χ at the same state is the third row, so that each difference point is solved once.
    let external = (coords.momentum * f_ext)[0];
    let rates_and_chi = |x: &DVector<f64>| {
        let (q, v) = state(x)?;
        let (r1, r2) = coords.eta_rates(plant, &q, &v);
        let y = Vector::<M>::from_iterator(x.rows(0, M).iter().copied());
        Some(DVector::from_column_slice(&[
            r1[0],
            r2[0] + external,
            chi(sample, &q, &v, &y),
        ]))
    };
    let jac = jacobian(&x0, &scales, 3, rates_and_chi)?;
    let cols = |idx: &[usize]| DMatrix::from_fn(2, idx.len(), |i, j| jac[(i, idx[j])]);
    let y_cols: Vec<usize> = (0..M).collect();
    let dy_cols: Vec<usize> = (M + 1..2 * M + 1).collect();
    let lin = InternalLinearization {
        p: cols(&[M, 2 * M + 1]),
        q: cols(&y_cols),
        r: cols(&dy_cols),
    };
    let form = LinearForm {
        a: DVector::from_fn(M, |i, _| jac[(2, i)]),
        b: DVector::from_fn(M, |i, _| jac[(2, M + 1 + i)]),
        gamma: DVector::from_column_slice(&[jac[(2, M)], jac[(2, 2 * M + 1)]]),
    };
    let dynamics = AffineDynamics::<N, L, M>::evaluate(plant, &q0, &v0, f_ext).ok()?;
    let y_acc = dynamics.output_drift + dynamics.gain * row.u_ff - row.ddy;
    let r_eta = rates_and_chi(&x0)?.rows(0, 2)
        - DVector::from_column_slice(&[x_rate[M], x_rate[2 * M + 1]]);
    let chi_residual = form.gamma.dot(&r_eta);
    Some(RowLinearization {
        t: row.t,
        lin,
        form,
        gain: dynamics.gain,
        y_acc: DVector::from_column_slice(y_acc.as_slice()),
        y_acc_without_feedforward: DVector::from_column_slice(
            (dynamics.output_drift - row.ddy).as_slice(),
        ),
        chi_residual,
    })
}

/// The form of the time derivative of the middle form of `forms` (three neighbouring rows,
/// `spacing` apart) along the linearization `lin` there: the frozen derivative plus the rate of
/// the coefficients. Its w = δy″ coefficient is the middle form's `b`.
fn derivative(forms: [&LinearForm; 3], lin: &InternalLinearization, spacing: f64) -> LinearForm {
    let rate = |f: fn(&LinearForm) -> &DVector<f64>| (f(forms[2]) - f(forms[0])) / (2.0 * spacing);
    let frozen = forms[1].derivative_frozen(lin);
    LinearForm {
        a: frozen.a + rate(|f| &f.a),
        b: frozen.b + rate(|f| &f.b),
        gamma: frozen.gamma + rate(|f| &f.gamma),
    }
}

/// Zeros of the new output on the linearized true plant: with c_jᵀδy ≡ 0, δy = d σ along the
/// free direction d; the single-input system σ″ = input, δη′ = P δη + Q d σ + R d σ′, output χ.
fn zeros_of<const M: usize>(
    lin: &InternalLinearization,
    form: &LinearForm,
    directions: &Matrix<M, M>,
) -> Vec<nalgebra::Complex<f64>> {
    let others: Vec<Vector<M>> = (0..M - 1).map(|j| directions.row(j).transpose()).collect();
    let d = free_direction(&others);
    let mut f = DMatrix::<f64>::zeros(4, 4);
    f[(0, 1)] = 1.0;
    let (qd, rd) = (&lin.q * &d, &lin.r * &d);
    for i in 0..2 {
        f[(2 + i, 0)] = qd[i];
        f[(2 + i, 1)] = rd[i];
        for j in 0..2 {
            f[(2 + i, 2 + j)] = lin.p[(i, j)];
        }
    }
    let g = DVector::from_column_slice(&[0.0, 1.0, 0.0, 0.0]);
    let h =
        DVector::from_column_slice(&[form.a.dot(&d), form.b.dot(&d), form.gamma[0], form.gamma[1]]);
    polynomial_roots(&transfer_numerator(&f, &g, &h), lin.p.norm().max(1.0))
}

/// The law's χ from a measured state of the nominal `model`'s kinematics: χ = m δz + n δη2 +
/// kᵀδy in the momentum chart (`docs/funnel-feedback.md` §3), the tip measurement unfiltered.
pub fn momentum_chart_chi<Mo, const N: usize, const L: usize, const M: usize>(
    model: &Mo,
    coords: &InternalCoordinates<N, 1>,
    s: &ScheduleSample<M>,
    q: &Vector<N>,
    v: &Vector<N>,
    y: &Vector<M>,
) -> f64
where
    Mo: Model<N, L, M>,
{
    s.new_output(&s.deviation(model, coords, q, v, y))[0]
}

/// Rows between two coverage checks along the reference (a 1 ms table: every 50 ms).
pub const ROW_STRIDE: usize = 50;

/// The checks at every `stride`-th row of the reference (away from its first and last three
/// four rows, which the time differences need) for the TRUE `plant` seen through the law's new
/// output `chi` of the nominal `schedule`, with the chains' scaling of `design` and `funnel`;
/// `f_ext(t)` is the generalized force of the plant's disturbances at t (part of the drift).
#[allow(clippy::too_many_arguments)]
pub fn check_rows<Mo, const N: usize, const L: usize, const M: usize>(
    plant: &Mo,
    schedule: &NewOutputSchedule<M>,
    design: &ChainDesign,
    funnel: &ExponentialFunnel,
    rows: &[TableSample<N, M, 2>],
    stride: usize,
    f_ext: impl Fn(f64) -> Vector<N>,
    chi: impl Fn(&ScheduleSample<M>, &Vector<N>, &Vector<N>, &Vector<M>) -> f64,
) -> Vec<RowCheck>
where
    Mo: Model<N, L, M> + InternalModel<N>,
{
    let spacing = schedule.period();
    let coords = plant.internal_coordinates();
    let at = |i: usize| {
        linearize_row::<Mo, N, L, M>(
            plant,
            coords,
            [&rows[i - 1], &rows[i], &rows[i + 1]],
            spacing,
            &schedule.samples()[i],
            &f_ext(rows[i].t),
            &chi,
        )
    };
    let w = design.omega;
    (4..rows.len().saturating_sub(4))
        .step_by(stride.max(1))
        .filter_map(|i| {
            let r: Vec<RowLinearization<M>> = (i - 2..=i + 2).map(at).collect::<Option<_>>()?;
            let first: Vec<LinearForm> = (1..4)
                .map(|j| {
                    derivative(
                        [&r[j - 1].form, &r[j].form, &r[j + 1].form],
                        &r[j].lin,
                        spacing,
                    )
                })
                .collect();
            let second = derivative([&first[0], &first[1], &first[2]], &r[2].lin, spacing);
            let mid = &r[2];
            // (H2) Γ̃_true = [c_jᵀ; p_trueᵀ] S_true with p_true the δy″ coefficient of χ‴, in
            // the units of the levels: row j scaled by ϕc/ω², the χ row by ϕχ/ω³.
            let rho = funnel.radius(mid.t);
            let level_scale = |row: usize| {
                if row + 1 == M {
                    1.0 / (design.scale_chi * rho * w * w * w)
                } else {
                    1.0 / (design.scale_other * rho * w * w)
                }
            };
            let mut a_true = Matrix::<M, M>::zeros();
            for j in 0..M - 1 {
                a_true.set_row(j, &schedule.directions.row(j));
            }
            for c in 0..M {
                a_true[(M - 1, c)] = second.b[c];
            }
            let ratio = a_true * mid.gain * schedule.samples()[i].gain_inv;
            let scaled = DMatrix::from_fn(M, M, |a, b| {
                let (ab, ba) = (
                    ratio[(a, b)] * level_scale(a) / level_scale(b),
                    ratio[(b, a)] * level_scale(b) / level_scale(a),
                );
                0.5 * (ab + ba)
            });
            let gain_ratio = scaled
                .symmetric_eigenvalues()
                .iter()
                .fold(f64::INFINITY, |m, &e| m.min(e));
            let coupling = Coupling::of(&Matrix::<M, M>::from_fn(|a, b| {
                ratio[(a, b)] * level_scale(a) / level_scale(b)
            }));
            let drift = a_true * Vector::<M>::from_column_slice(mid.y_acc.as_slice());
            // Per unit of the row's share k(t)/k of the top-level gain (§4 item 5): the
            // authority at t is ½ k(t) A(ē_top).
            let share = design.gain_factor(funnel, mid.t);
            let in_levels = |d: &Vector<M>| {
                (0..M).fold(0.0f64, |m, j| m.max((d[j] * level_scale(j)).abs())) / share
            };
            let top_drift = in_levels(&drift);
            let feedback_drift = in_levels(
                &(a_true
                    * Vector::<M>::from_column_slice(mid.y_acc_without_feedforward.as_slice())),
            );
            Some(RowCheck {
                t: mid.t,
                zeros: zeros_of(&mid.lin, &mid.form, &schedule.directions),
                gain_ratio,
                coupling,
                top_drift,
                feedback_drift,
                residual_floor: design.recovery * mid.chi_residual.abs()
                    / (schedule.samples()[i].p.norm() * rho),
            })
        })
        .collect()
}

/// The constant biases, per unit of b_max, at which the plant hypotheses (H1)–(H4) and the
/// sampled criterion are evaluated besides b = 0 when the adaptive bias is on
/// (`docs/funnel-feedback.md` §3b): an estimate on a grid, like the hypotheses themselves.
pub const BIAS_GRID: [f64; 2] = [0.5, 1.0];

/// Margin on the smallest true-to-nominal gain ratio (H2).
pub const GAIN_RATIO_MARGIN: f64 = 0.2;

/// Margin on the row dominance of the top levels' coupling (H2′): the same as (H2)'s, which it
/// equals for one output.
pub const DOMINANCE_MARGIN: f64 = GAIN_RATIO_MARGIN;

/// Fraction of the top level's authority k A(ē_top) the feedforward's drift may take (H3).
pub const DRIFT_SHARE: f64 = 0.5;

/// Share of the y funnel the residual floor may take (H4): the rest is left to the chains'
/// transients and the sensor noise.
pub const FLOOR_SHARE: f64 = 0.6;

/// The coverage verdict for one true plant (setup's estimate, `docs/funnel-feedback.md` §5b).
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct PlantCoverage {
    /// Reference rows checked.
    pub rows: usize,
    /// Zeros of modulus below it count (1/s): ω k A′(ē_top), the chain's largest local gain on
    /// the range the sampled criterion certifies. A right-half-plane zero beyond it is a
    /// parasitic path faster than the loop.
    pub band: f64,
    /// Largest real part of a zero inside the band (1/s); must be ≤ −`stable_margin`.
    pub worst_zero: f64,
    /// The decay the zero dynamics need (1/s): sup ϕ′/ϕ, the funnel's fastest shrink rate.
    pub stable_margin: f64,
    /// Smallest true-to-nominal gain ratio along the reference; must be ≥ [`GAIN_RATIO_MARGIN`].
    pub gain_ratio: f64,
    /// The worst coupling of the top levels along the reference; its row dominance must be
    /// ≥ [`DOMINANCE_MARGIN`] (H2′).
    pub coupling: Coupling,
    /// Largest top-level drift of the feedforward error per unit of the gain share k(t)/k;
    /// must be ≤ [`DRIFT_SHARE`] k A(ē_top).
    pub top_drift: f64,
    /// The drift limit [`DRIFT_SHARE`] k A(ē_top).
    pub drift_limit: f64,
    /// `top_drift` / k: the drift relative to the gain, which the top levels' box of
    /// [`super::top_level`] compares with the gain function Â(E).
    pub relative_drift: f64,
    /// The largest [`RowCheck::feedback_drift`] / k: the same for fb alone.
    pub relative_feedback_drift: f64,
    /// Largest residual floor of the y error per unit ρ_y; must be ≤ [`FLOOR_SHARE`].
    pub residual_floor: f64,
    /// The constant biases b the rows were checked at: 0 alone without the adaptive bias,
    /// 0, b_max/2 and b_max with it ([`BIAS_GRID`]; b′ = 0, frozen like the rest).
    pub biases: Vec<f64>,
    /// Every hypothesis holds with its margin.
    pub covered: bool,
    /// The hypotheses that fail, in words (empty when covered).
    pub failed: Vec<String>,
    /// (H3)'s drift row by row relative to the full gain k (a planned start runs it), [t (s),
    /// [`RowCheck::top_drift`] k(t)/k², [`RowCheck::feedback_drift`] k(t)/k²]: what a planned start's
    /// authority claim rescales onto its narrower radius ρ̃ at each row's time
    /// (`docs/funnel-feedback.md` §5d). Not written into the certificate (its maxima are there).
    #[serde(skip)]
    pub drift_profile: Vec<[f64; 3]>,
}

impl PlantCoverage {
    /// The verdict from the row checks.
    pub fn from_rows(
        checks: &[RowCheck],
        design: &ChainDesign,
        funnel: &ExponentialFunnel,
    ) -> Self {
        let band = design.omega * design.gain * chain_gain_slope(TOP_LEVEL_RANGE);
        let stable_margin = funnel_growth_rate(funnel);
        let drift_limit = DRIFT_SHARE * design.gain * chain_gain(TOP_LEVEL_RANGE);
        let mut worst_zero = f64::NEG_INFINITY;
        let (mut gain_ratio, mut top_drift, mut floor) = (f64::INFINITY, 0.0f64, 0.0f64);
        let mut feedback_drift = 0.0f64;
        let mut coupling = Coupling {
            diagonal: [f64::INFINITY, f64::NEG_INFINITY],
            off_diagonal: 0.0,
            dominance: f64::INFINITY,
        };
        for c in checks {
            coupling = coupling.worst(c.coupling);
            for z in c.zeros.iter().filter(|z| z.norm() < band) {
                worst_zero = worst_zero.max(z.re);
            }
            gain_ratio = gain_ratio.min(c.gain_ratio);
            top_drift = top_drift.max(c.top_drift);
            feedback_drift = feedback_drift.max(c.feedback_drift);
            floor = floor.max(c.residual_floor);
        }
        let mut failed = Vec::new();
        if checks.is_empty() {
            failed.push("the true plant could not be linearized along the reference".into());
        }
        if worst_zero > -stable_margin {
            failed.push(format!(
                "(H1) a zero of the new output on the true plant at Re = {worst_zero:+.2} 1/s \
                 (inside the loop's band {band:.0} 1/s; needs <= -{stable_margin:.2})"
            ));
        }
        if gain_ratio < GAIN_RATIO_MARGIN {
            failed.push(format!(
                "(H2) true-to-nominal high-frequency gain ratio {gain_ratio:.3} (needs >= \
                 {GAIN_RATIO_MARGIN})"
            ));
        }
        if coupling.dominance.is_nan() || coupling.dominance < DOMINANCE_MARGIN {
            failed.push(format!(
                "(H2') row dominance of the top levels' coupling {:.3} (needs >= \
                 {DOMINANCE_MARGIN}): diagonal {:.3} ... {:.3}, off-diagonal row sum up to {:.3}",
                coupling.dominance,
                coupling.diagonal[0],
                coupling.diagonal[1],
                coupling.off_diagonal
            ));
        }
        if top_drift > drift_limit {
            failed.push(format!(
                "(H3) feedforward drift on the top level {top_drift:.3} (needs <= {drift_limit:.3})"
            ));
        }
        if floor > FLOOR_SHARE {
            failed.push(format!(
                "(H4) residual floor of the y error {floor:.3} of the funnel (needs <= {FLOOR_SHARE})"
            ));
        }
        Self {
            rows: checks.len(),
            band,
            worst_zero,
            stable_margin,
            gain_ratio,
            coupling,
            top_drift,
            drift_limit,
            relative_drift: top_drift / design.gain,
            relative_feedback_drift: feedback_drift / design.gain,
            residual_floor: floor,
            biases: vec![0.0],
            covered: failed.is_empty(),
            failed,
            drift_profile: checks
                .iter()
                .map(|c| {
                    let full = design.gain_factor(funnel, c.t) / design.gain;
                    [c.t, c.top_drift * full, c.feedback_drift * full]
                })
                .collect(),
        }
    }

    /// The drift a planned start's top levels meet (`docs/funnel-feedback.md` §5d, the
    /// authority claim), relative to the gain like `relative_drift`: the largest over the rows
    /// of (H3)'s drift rescaled onto the law's radius, drift(t_i) ρ_y(t_i)/ρ̃(t_i) (the level
    /// funnels are constant multiples of ρ̃ instead of ρ_y), plus the plan's own drift
    /// `plan_drift` on the rows up to `plan_end` (s) and on the first row after it — the
    /// feedforward error's drift with the feedforward (`with_feedforward`), the whole demand's
    /// for fb, as the sampled box (S′) takes them. `ratio(t)` = ρ_y(t)/ρ̃(t) ≥ 1. NaN without
    /// rows.
    pub fn planned_start_drift(
        &self,
        with_feedforward: bool,
        ratio: impl Fn(f64) -> f64,
        plan_drift: f64,
        plan_end: f64,
    ) -> f64 {
        let column = if with_feedforward { 1 } else { 2 };
        // The plan's drift goes with every row up to its end and with the first row after it,
        // so that rows checked sparsely (a stride) still meet it once.
        let after = self
            .drift_profile
            .iter()
            .map(|row| row[0])
            .filter(|&t| t > plan_end)
            .fold(f64::INFINITY, f64::min);
        let last = if after.is_finite() { after } else { plan_end };
        self.drift_profile.iter().fold(
            if self.drift_profile.is_empty() {
                f64::NAN
            } else {
                0.0
            },
            |worst, row| {
                let own = if row[0] <= last { plan_drift } else { 0.0 };
                worst.max(row[column] * ratio(row[0]) + own)
            },
        )
    }
}

/// Why the coverage could not be estimated.
#[derive(Debug, thiserror::Error)]
pub enum CoverageError {
    /// The feedforward table does not fit the model.
    #[error(transparent)]
    Table(#[from] funnelrt_shared::table::TableError),
    /// The new output cannot be built along the reference.
    #[error(transparent)]
    Schedule(#[from] super::schedule::ScheduleError),
    /// The sampled criterion refuses the rate.
    #[error(transparent)]
    Rate(super::non_minimum_phase::SampledCriterionError),
    /// The level lemma's conditions fail for the scenario's funnel and time scale.
    #[error("the a-priori level bounds fail: {0}")]
    Levels(Box<LevelBounds>),
    /// The adaptive bias's largest value cancels p somewhere.
    #[error(transparent)]
    Bias(super::adaptive_bias::BiasTooLarge),
    /// The adaptive bias's range may cancel p or turn it into the c directions.
    #[error(transparent)]
    BiasRange(super::bias_range::BiasRangeError),
}

impl CoverageError {
    /// The chain sizing's refusal as the coverage reports it.
    fn of_sizing(e: ChainSizingError) -> Self {
        match e {
            ChainSizingError::Levels(levels) => Self::Levels(levels),
            ChainSizingError::Rate(rate) => Self::Rate(rate),
            ChainSizingError::Bias(bias) => Self::Bias(bias),
            ChainSizingError::BiasRange(range) => Self::BiasRange(range),
        }
    }
}

/// The nominal side of a coverage estimate, built once per scenario: the law's schedule and
/// chain design along the table's reference, as setup builds them for the law.
pub struct NominalLaw<'a, Mo, const N: usize, const M: usize> {
    model: &'a Mo,
    coords: InternalCoordinates<N, 1>,
    schedule: NewOutputSchedule<M>,
    /// The schedule at the constant biases [`BIAS_GRID`] · b_max (empty without the bias).
    biased: Vec<(f64, NewOutputSchedule<M>)>,
    design: ChainDesign,
    funnel: ExponentialFunnel,
    disturbances: Vec<Disturbance>,
    rows: Vec<TableSample<N, M, 2>>,
}

impl<'a, Mo, const N: usize, const M: usize> NominalLaw<'a, Mo, N, M> {
    /// The schedule and design of the scenario's non-minimum-phase law for the nominal `model`.
    pub fn new<const L: usize>(
        scenario: &Scenario,
        model: &'a Mo,
        table: &FeedforwardTable,
    ) -> Result<Self, CoverageError>
    where
        Mo: Model<N, L, M> + InternalModel<N>,
    {
        Self::with_design::<L>(
            scenario,
            model,
            table,
            &NewOutputDesign::of(&scenario.control),
        )
    }

    /// [`Self::new`] for the new output's free choices `output`.
    pub fn with_design<const L: usize>(
        scenario: &Scenario,
        model: &'a Mo,
        table: &FeedforwardTable,
        output: &NewOutputDesign,
    ) -> Result<Self, CoverageError>
    where
        Mo: Model<N, L, M> + InternalModel<N>,
    {
        table.check_dimensions::<N, M, 2>()?;
        let rows: Vec<TableSample<N, M, 2>> = (0..table.len()).map(|i| table.sample(i)).collect();
        let coords = model.internal_coordinates();
        let schedule = NewOutputSchedule::build_designed(
            &ZeroDynamics::new(model, coords),
            &rows,
            table.sample_period(),
            output,
        )?;
        let (_, design) =
            ChainDesign::for_scenario(&schedule, scenario).map_err(CoverageError::of_sizing)?;
        Ok(Self::assembled(scenario, model, rows, schedule, design))
    }

    /// [`Self::new`] on the rate-free part of the law's setup `setup`
    /// ([`RateFreeSetup`], computed for the same scenario apart from its rate): only the
    /// chain's sizing at the scenario's rate is done here (a sweep over rates computes the
    /// schedule once).
    pub fn on_setup(
        scenario: &Scenario,
        model: &'a Mo,
        setup: &RateFreeSetup<N, M>,
    ) -> Result<Self, CoverageError>
    where
        Mo: InternalModel<N>,
    {
        let (rows, schedule, levels) = setup.parts();
        let (_, design) = ChainDesign::sized(schedule, scenario, levels.clone())
            .map_err(CoverageError::of_sizing)?;
        Ok(Self::assembled(
            scenario,
            model,
            rows.to_vec(),
            schedule.clone(),
            design,
        ))
    }

    /// The nominal side from its parts, with the schedules at the adaptive bias's grid.
    fn assembled(
        scenario: &Scenario,
        model: &'a Mo,
        rows: Vec<TableSample<N, M, 2>>,
        schedule: NewOutputSchedule<M>,
        design: ChainDesign,
    ) -> Self
    where
        Mo: InternalModel<N>,
    {
        let coords = model.internal_coordinates();
        let biased = design
            .bias_range
            .map(|range| {
                BIAS_GRID
                    .iter()
                    .map(|f| (f * range.max, schedule.with_constant_bias(f * range.max)))
                    .collect()
            })
            .unwrap_or_default();
        Self {
            model,
            coords,
            schedule,
            biased,
            design,
            funnel: scenario.funnel,
            disturbances: scenario.plant.disturbances.clone(),
            rows,
        }
    }

    /// Range of the frozen stable eigenvalue of the nominal internal dynamics along the
    /// reference (1/s), from the schedule.
    pub fn frozen_stable(&self) -> [f64; 2] {
        self.schedule.frozen_stable
    }

    /// The law's schedule along the reference.
    pub fn schedule(&self) -> &NewOutputSchedule<M> {
        &self.schedule
    }

    /// The schedules the checks run on: the law's (b = 0) and, with the adaptive bias, those at
    /// the constant biases of [`BIAS_GRID`], each with its b.
    fn schedules(&self) -> impl Iterator<Item = (f64, &NewOutputSchedule<M>)> {
        std::iter::once((0.0, &self.schedule)).chain(self.biased.iter().map(|(b, s)| (*b, s)))
    }

    /// The bounds of |p| and R over the adaptive bias's range and the radius of y the funnels
    /// certify for every bias of it (`docs/funnel-feedback.md` §3b); `None` without the bias.
    pub fn bias_certificate(&self) -> Option<(BiasRange, f64)> {
        self.design
            .bias_range
            .zip(self.design.certified_radius_biased::<M>())
    }

    /// The verdict for the true `plant` under the scenario's disturbances, checking every
    /// `stride`-th reference row, at b = 0 and, with the adaptive bias, at the biases of
    /// [`BIAS_GRID`] (the worst of all).
    pub fn coverage<const L: usize>(&self, plant: &Mo, stride: usize) -> PlantCoverage
    where
        Mo: Model<N, L, M> + InternalModel<N>,
    {
        self.coverage_under::<L>(plant, &self.disturbances, stride)
    }

    /// [`Self::coverage`] under the disturbances `disturbances` instead of the scenario's: the
    /// schedules and design are the nominal side, built once, so that a sweep checks each drawn
    /// (plant, disturbances) against one set-up law.
    pub fn coverage_under<const L: usize>(
        &self,
        plant: &Mo,
        disturbances: &[Disturbance],
        stride: usize,
    ) -> PlantCoverage
    where
        Mo: Model<N, L, M> + InternalModel<N>,
    {
        let mut checks = Vec::new();
        for (_, schedule) in self.schedules() {
            checks.extend(check_rows::<Mo, N, L, M>(
                plant,
                schedule,
                &self.design,
                &self.funnel,
                &self.rows,
                stride,
                |t| {
                    let mut f = Vector::<N>::zeros();
                    for d in disturbances.iter().filter(|d| t >= d.t_start) {
                        f[d.coordinate] += d.value;
                    }
                    f
                },
                |s, q, v, y| {
                    momentum_chart_chi::<Mo, N, L, M>(self.model, &self.coords, s, q, v, y)
                },
            ));
        }
        let mut coverage = PlantCoverage::from_rows(&checks, &self.design, &self.funnel);
        coverage.biases = self.schedules().map(|(b, _)| b).collect();
        coverage
    }

    /// The sampled-data criterion of the scenario's chain at `rate_hz` for a law that runs
    /// with (`true`) or without the feedforward (`docs/funnel-feedback.md` §6).
    /// With the adaptive bias, the worst (least rate slack) over b = 0 and [`BIAS_GRID`].
    pub fn sampled(&self, rate_hz: f64, with_feedforward: bool) -> SampledCriterion {
        self.schedules()
            .map(|(_, schedule)| {
                SampledCriterion::evaluate(
                    &self.design,
                    schedule,
                    &self.funnel,
                    &self.rows,
                    rate_hz,
                    with_feedforward,
                )
            })
            .min_by(|a, b| a.rate_slack_hz.total_cmp(&b.rate_slack_hz))
            .expect("the law's own schedule is always there")
    }

    /// Estimated standard deviation of the χ chain's top level that white velocity noise of
    /// standard deviation `v_std` (on every coordinate) causes through the momentum observer
    /// (`docs/funnel-feedback.md` §4 item 4): the measured momentum η2 = N M(q) v carries
    /// σ_η ≤ ‖N M(q)‖₂ σ_v, the third stage's rate passes σ_η √(Δt/(2τ2))/(τ1 τ3), times |n|
    /// into level 2 and ϕχ/ω² into the top level at the narrowest funnel ε∞. `None` without a
    /// third stage (the two-stage observer passes the noise with 1/(τ1 τ2), not estimated here).
    pub fn velocity_noise_level<const L: usize>(&self, v_std: f64, rate_hz: f64) -> Option<f64>
    where
        Mo: Model<N, L, M>,
    {
        let d = &self.design;
        let [tau1, tau2, tau3] = [
            d.rate_time_constant,
            d.residual_time_constant,
            d.smoothing_time_constant,
        ];
        if v_std == 0.0 {
            return Some(0.0);
        }
        if tau3 <= 0.0 {
            return None;
        }
        let mut mass = Matrix::<N, N>::zeros();
        let mut worst = 0.0f64;
        for (row, sample) in self.rows.iter().zip(self.schedule.samples()) {
            self.model.mass_matrix(&row.q, &mut mass);
            let eta_gain = (self.coords.momentum * mass).norm();
            worst = worst.max(eta_gain * sample.n[0].abs());
        }
        let per_sample = (1.0 / rate_hz / (2.0 * tau2)).sqrt() / (tau1 * tau3);
        let phi = 1.0 / (d.scale_chi * self.funnel.eps_inf);
        Some(phi * worst * v_std * per_sample / (d.omega * d.omega))
    }

    /// Estimated jump of the χ chain's top level that the scenario's disturbance steps cause
    /// before the momentum observer follows them (`docs/funnel-feedback.md` §5b, claim (H5)): a
    /// step f on coordinate i jumps the unactuated momentum's rate by Δd = N_i f (zero on an
    /// actuated coordinate, N B = 0), which level 1 misses by n Δd and level 2 by about λ n Δd
    /// until the observer's stages catch up; in top-level units at the step's time,
    /// ϕχ |n| |Δd| (λ/ω² + 1/ω) (the second term through A(e1) with A′ ≥ 1). The largest over
    /// the disturbances; 0 without any.
    pub fn disturbance_jump_level(&self) -> f64 {
        self.disturbance_jump_level_under(&self.disturbances)
    }

    /// [`Self::disturbance_jump_level`] for the disturbance steps `disturbances` instead of the
    /// scenario's (a pulse is two steps, each judged on its own).
    pub fn disturbance_jump_level_under(&self, disturbances: &[Disturbance]) -> f64 {
        let d = &self.design;
        let samples = self.schedule.samples();
        let period = self.schedule.period();
        let t0 = self.rows.first().map_or(0.0, |r| r.t);
        disturbances
            .iter()
            .map(|dist| {
                let jump = (self.coords.momentum[(0, dist.coordinate)] * dist.value).abs();
                let i = (((dist.t_start - t0) / period).round().max(0.0) as usize)
                    .min(samples.len().saturating_sub(1));
                let Some(s) = samples.get(i) else {
                    return 0.0;
                };
                let phi = 1.0 / (d.scale_chi * self.funnel.radius(dist.t_start));
                phi * s.n[0].abs() * jump * (s.lambda.abs() / (d.omega * d.omega) + 1.0 / d.omega)
            })
            .fold(0.0, f64::max)
    }

    /// The lemma's worst case of the lower levels' share of the top levels' drift relative to
    /// the gain, [χ, c] / k, with the top levels in |e| ≤ `top`
    /// ([`super::top_level::lower_level_drift`]; `docs/funnel-feedback.md` §10, step T2).
    pub fn lower_level_drift(&self, top: f64) -> [f64; 2] {
        let d = &self.design;
        let mu = funnel_growth_rate(&self.funnel) / d.omega;
        super::top_level::lower_level_drift(mu, [d.level0_bound, d.level1_bound], top)
            .map(|x| x / d.gain)
    }

    /// For each parameter of `parameters` alone, the largest relative decrease and increase
    /// (up to `limit`, resolution `limit/2⁸`) for which the plant stays covered, by bisection
    /// on the verdict (`perturb(name, factor)` builds the nominal model with that parameter
    /// scaled; `None` where the factor is not a valid model).
    pub fn parameter_ranges<const L: usize>(
        &self,
        parameters: &[&str],
        limit: f64,
        stride: usize,
        perturb: impl Fn(&str, f64) -> Option<Mo>,
    ) -> Vec<ParameterRange>
    where
        Mo: Model<N, L, M> + InternalModel<N>,
    {
        let covered = |name: &str, rel: f64| {
            perturb(name, 1.0 + rel).is_some_and(|p| self.coverage::<L>(&p, stride).covered)
        };
        let edge = |name: &str, sign: f64| {
            if covered(name, sign * limit) {
                return limit;
            }
            let (mut lo, mut hi) = (0.0, limit);
            for _ in 0..8 {
                let mid = 0.5 * (lo + hi);
                if covered(name, sign * mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            lo
        };
        parameters
            .iter()
            .map(|&name| ParameterRange {
                name: name.to_owned(),
                decrease: edge(name, -1.0),
                increase: edge(name, 1.0),
            })
            .collect()
    }
}

/// How far one parameter may move alone (relative) with the plant still covered.
#[derive(Clone, Debug, PartialEq, serde::Serialize)]
pub struct ParameterRange {
    /// The parameter (a built-in model's scenario field name, a mechanism file's
    /// `"ELEMENT.ATTRIBUTE"` key).
    pub name: String,
    /// Largest covered relative decrease (0.2 = −20 %).
    pub decrease: f64,
    /// Largest covered relative increase.
    pub increase: f64,
}
