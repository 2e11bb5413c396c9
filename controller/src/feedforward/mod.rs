//! The offline feedforward generator: from a scenario's nominal model and reference, the
//! servo-constraint inverse model (`docs/method.md` §4, feedforward by servo-constraints;
//! derivation in `docs/feedforward.md`) and the feedforward table ([`funnelrt_shared::table`]).
//!
//! ```no_run
//! use funnelrt_controller::feedforward::{generate, GeneratorOptions};
//! let scenario = funnelrt_shared::scenario::Scenario::load("scenarios/b-nominal.toml").unwrap();
//! let out = generate(&scenario, &GeneratorOptions::default(), &mut |_| {}).unwrap();
//! println!("{} rows, residual {:e}", out.table.len(), out.report.rms_residual);
//! ```
//!
//! - Minimum phase (no unstable eigenvalue of the internal dynamics at the initial rest, A1):
//!   forward integration ([`forward`]) from the internal equilibrium at y_ref(t0).
//! - Non-minimum phase (A2, B): a collocation BVP ([`bvp`]) on the scenario horizon, boundary
//!   conditions per [`BoundaryKind`] ([`boundary`]).
//!
//! Every table row is then rebuilt from the internal state through the servo-constraint
//! (q, v, u_ff exact for that state), with the relative-degree checks of `docs/method.md` §2
//! (internal dynamics without the DAE; the chart [G; h'; C] and the gain S invertible:
//! condition numbers below [`crate::internal::MAX_CONDITION`] at every row, and no sign change
//! of their determinants
//! between rows, which a singularity crossed between two samples would cause); a violation
//! names the time and the condition number or the determinants.

pub mod banded;
pub mod boundary;
pub mod bvp;
pub mod forward;
pub mod phase;

use std::time::Instant;

use funnelrt_shared::model::{Dimensions, Matrix, Model, Vector};
use funnelrt_shared::reference::Reference;
use funnelrt_shared::scenario::{Scenario, rest_output};
use funnelrt_shared::table::{FeedforwardTable, GeneratorInfo, TableIdentity, TableSample};
use funnelrt_shared::with_system;

use crate::funnel::setup::InternalModel;
use crate::internal::{InternalCoordinates, InternalError, OutputSample, ZeroDynamics};
use boundary::{Splitting, real_eigenvalues_2x2, row_basis};
use bvp::{BoundaryConditions, BoundaryRow, BvpError, BvpOptions, BvpSystem};

/// Which boundary conditions the non-minimum-phase BVP uses (`docs/feedforward.md` §3).
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum BoundaryKind {
    /// Classical stable inversion on the scenario horizon: start on the (linearized) unstable
    /// manifold of the initial equilibrium, end on the stable manifold of the final one.
    StableInversion,
    /// The simpler choice of `docs/method.md` §4 (feedforward by servo-constraints): η1
    /// prescribed (its rest value) at both ends of the horizon extended by `extension` seconds
    /// on each side (reference at rest there).
    PinnedPosition {
        /// Extension on each side (s), ≥ 0.
        extension: f64,
    },
}

impl BoundaryKind {
    /// Short name for headers and messages.
    pub fn name(&self) -> String {
        match self {
            Self::StableInversion => "stable-inversion".into(),
            Self::PinnedPosition { extension } => {
                format!("pinned-position(extension={extension}s)")
            }
        }
    }
}

/// Settings of the generator.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GeneratorOptions {
    /// BVP boundary conditions. Default: stable inversion.
    pub boundary: BoundaryKind,
    /// BVP solver settings (tolerance 1e-8 by default).
    pub bvp: BvpOptions,
    /// Table sample period (s); `None`: half the scenario's control period, so that the
    /// mid-interval lookup at t_k + T/2 falls on a row. Coarser tables are interpolated.
    pub sample_period: Option<f64>,
    /// Spacing of the initial BVP mesh (s).
    pub initial_spacing: f64,
}

impl Default for GeneratorOptions {
    fn default() -> Self {
        Self {
            boundary: BoundaryKind::StableInversion,
            bvp: BvpOptions::default(),
            sample_period: None,
            initial_spacing: 0.01,
        }
    }
}

/// [`GeneratorReport::method`] of a table whose internal dynamics were integrated forward
/// (stable zero dynamics).
pub const FORWARD_METHOD: &str = "forward-rk4";

/// [`GeneratorReport::method`] of a table from the boundary value problem of stable inversion
/// (a saddle mode).
pub const BVP_METHOD: &str = "bvp-lobatto3a";

/// Figures of one generator run, for the final line of the CLI and the docs.
#[derive(Clone, Debug, PartialEq)]
pub struct GeneratorReport {
    /// [`FORWARD_METHOD`] or [`BVP_METHOD`].
    pub method: &'static str,
    /// Boundary conditions (empty for forward integration).
    pub boundary: String,
    /// BVP: largest interval RMS residual; forward: Richardson error estimate (scaled).
    pub rms_residual: f64,
    /// BVP: largest scaled collocation residual of the nodal equations (0 for forward).
    pub newton_residual: f64,
    /// Mesh nodes or integration steps.
    pub nodes: usize,
    /// Newton iterations (BVP).
    pub newton_iterations: usize,
    /// Evaluations of the internal dynamics.
    pub rate_evaluations: usize,
    /// Wall-clock time of the solve, without table sampling (s).
    pub solve_seconds: f64,
    /// Eigenvalues of the internal dynamics linearized at the initial rest (when K = 1).
    pub eigenvalues_start: Option<[f64; 2]>,
    /// Unstable dimension at the initial rest.
    pub unstable: usize,
    /// Largest condition number of S along the table.
    pub max_gain_condition: f64,
    /// Largest condition number of [G; h'; C] along the table.
    pub max_chart_condition: f64,
}

/// A generated table with its report.
#[derive(Clone, Debug)]
pub struct Generated {
    /// The table.
    pub table: FeedforwardTable,
    /// How it went.
    pub report: GeneratorReport,
}

/// Why no table could be generated.
#[derive(Debug, thiserror::Error)]
pub enum FeedforwardError {
    /// No internal equilibrium at a rest output.
    #[error("no internal equilibrium at the {which} rest output: {source}")]
    Equilibrium {
        /// `start` or `end`.
        which: &'static str,
        /// Cause.
        source: InternalError,
    },
    /// The linearization at a rest has eigenvalues on the imaginary axis.
    #[error(
        "internal dynamics at the {which} rest have eigenvalues on the imaginary axis: no stable/unstable splitting"
    )]
    NoSplitting {
        /// `start` or `end`.
        which: &'static str,
    },
    /// A relative-degree condition fails along the reference.
    #[error("relative-degree check failed at t = {t:.6} s: {source}")]
    RelativeDegree {
        /// Time of the failing sample (s).
        t: f64,
        /// Which matrix and its condition number.
        source: InternalError,
    },
    /// det S or det [G; h'; C] changes sign between two table rows: singular in between.
    #[error(
        "relative-degree check failed between t = {t_before:.6} s and t = {t_after:.6} s: det {matrix} changes sign ({det_before:.3e} -> {det_after:.3e}), so {matrix} is singular in between"
    )]
    SingularCrossing {
        /// `S` or `[G; h'; C]`.
        matrix: &'static str,
        /// Last time with the old sign (s).
        t_before: f64,
        /// First time with the new sign (s).
        t_after: f64,
        /// Determinant before.
        det_before: f64,
        /// Determinant after.
        det_after: f64,
    },
    /// The forward integration failed.
    #[error("forward integration of the internal dynamics failed at t = {t:.6} s: {source}")]
    Forward {
        /// Time (s).
        t: f64,
        /// Cause.
        source: InternalError,
    },
    /// The BVP solver failed.
    #[error("inverse-model BVP: {0}")]
    Bvp(#[from] BvpError<InternalError>),
    /// A generator option outside its range.
    #[error("{field} = {value}: allowed {allowed}")]
    Option {
        /// Option name.
        field: &'static str,
        /// Value.
        value: f64,
        /// Allowed range in words.
        allowed: &'static str,
    },
}

/// The internal dynamics along the reference as a BVP right-hand side, Newton for q warm-started
/// from the previous evaluation.
struct ServoBvp<'a, Mdl, const N: usize, const L: usize, const M: usize, const K: usize> {
    dynamics: ZeroDynamics<'a, Mdl, N, L, M, K>,
    reference: Reference<M>,
    q_last: Vector<N>,
}

fn reference_sample<const M: usize>(r: &Reference<M>, t: f64) -> OutputSample<M> {
    let d = r.evaluate(t);
    [d[0], d[1], d[2]]
}

impl<Mdl, const N: usize, const L: usize, const M: usize, const K: usize, const D: usize>
    BvpSystem<D> for ServoBvp<'_, Mdl, N, L, M, K>
where
    Mdl: Model<N, L, M>,
{
    type Error = InternalError;
    fn rate(&mut self, t: f64, z: &Vector<D>) -> Result<Vector<D>, InternalError> {
        let yref = reference_sample(&self.reference, t);
        let (dz, s) = self.dynamics.rate(&yref, z, &self.q_last)?;
        self.q_last = s.q;
        Ok(dz)
    }

    /// Forward differences as the default, except that the η1' columns reuse the configuration
    /// (q depends on η1 only), which saves Newton's method for half the columns.
    fn jacobian(
        &mut self,
        t: f64,
        z: &Vector<D>,
        f: &Vector<D>,
    ) -> Result<(Matrix<D, D>, usize), InternalError> {
        let yref = reference_sample(&self.reference, t);
        let eta1 = z.fixed_rows::<K>(0).into_owned();
        let eta1_d = z.fixed_rows::<K>(K).into_owned();
        let (q, jac) = self.dynamics.coords.recover_configuration(
            self.dynamics.model,
            &yref[0],
            &eta1,
            &self.q_last,
        )?;
        self.q_last = q;
        let mut a = funnelrt_shared::model::Matrix::<D, D>::zeros();
        for j in 0..D {
            let h = 1e-7 * (1.0 + z[j].abs());
            let mut zp = *z;
            zp[j] += h;
            let fp = if j < K {
                <Self as BvpSystem<D>>::rate(self, t, &zp)?
            } else {
                let mut d = eta1_d;
                d[j - K] += h;
                let s = self.dynamics.servo_at(&yref, q, &jac, &d, false)?;
                let mut fp = Vector::<D>::zeros();
                fp.fixed_rows_mut::<K>(0).copy_from(&d);
                fp.fixed_rows_mut::<K>(K).copy_from(&s.eta1_dd);
                fp
            };
            a.set_column(j, &((fp - f) / h));
        }
        Ok((a, D + 1))
    }
}

/// Generates the feedforward table of a scenario (its nominal model and reference).
pub fn generate(
    scenario: &Scenario,
    opts: &GeneratorOptions,
    progress: &mut dyn FnMut(&bvp::Progress),
) -> Result<Generated, FeedforwardError> {
    let identity = TableIdentity::of_scenario(scenario);
    let period = opts
        .sample_period
        .unwrap_or(0.5 * scenario.control_period());
    let span = scenario.horizon[1] - scenario.horizon[0];
    if !(period.is_finite() && period >= 1e-6 && period <= 0.5 * span) {
        return Err(FeedforwardError::Option {
            field: "sample_period",
            value: period,
            allowed: "1e-6 s <= period <= half the horizon",
        });
    }
    if let BoundaryKind::PinnedPosition { extension } = opts.boundary
        && !(extension.is_finite() && extension >= 0.0)
    {
        return Err(FeedforwardError::Option {
            field: "extension",
            value: extension,
            allowed: ">= 0 (s)",
        });
    }
    let name = scenario.name.clone();
    with_system!(&scenario.system, Mdl, |model, _, rest| {
        let reference = scenario.reference::<{ Mdl::M }>(rest_output(model, rest));
        generate_for::<_, { Mdl::N }, { Mdl::L }, { Mdl::M }, { Mdl::K }, { 2 * Mdl::K }>(
            model,
            model.internal_coordinates(),
            reference,
            scenario.horizon,
            *rest,
            name,
            identity,
            period,
            opts,
            progress,
        )
    })
}

/// The generator for one model; D = 2K is the internal state dimension (and the η columns).
/// Three phases: the internal equilibria at the horizon's ends ([`Inversion::ends`]), the
/// internal state on the table grid (forward integration or the BVP), the table rows from it.
#[allow(clippy::too_many_arguments)]
pub fn generate_for<
    Mdl,
    const N: usize,
    const L: usize,
    const M: usize,
    const K: usize,
    const D: usize,
>(
    model: &Mdl,
    coords: InternalCoordinates<N, K>,
    reference: Reference<M>,
    horizon: [f64; 2],
    q_rest: Vector<N>,
    scenario_name: String,
    identity: TableIdentity,
    period: f64,
    opts: &GeneratorOptions,
    progress: &mut dyn FnMut(&bvp::Progress),
) -> Result<Generated, FeedforwardError>
where
    Mdl: Model<N, L, M>,
{
    let [t0, t1] = horizon;
    let inversion = Inversion {
        dynamics: ZeroDynamics::new(model, coords),
        reference,
        t0,
        period,
        steps: ((t1 - t0) / period).round() as usize,
    };
    let ends = inversion.ends::<D>(horizon, q_rest)?;
    let split_a =
        Splitting::of(&ends.jacobian[0]).ok_or(FeedforwardError::NoSplitting { which: "start" })?;
    let eigenvalues_start = (D == 2).then(|| {
        let a2 = Matrix::<2, 2>::from_fn(|r, c| ends.jacobian[0][(r, c)]);
        real_eigenvalues_2x2(&a2)
    });
    let started = Instant::now();
    let (states, mut report) = if split_a.unstable == 0 {
        inversion.forward_states(&ends)?
    } else {
        inversion.bvp_states(&ends, &split_a, horizon, opts, progress)?
    };
    report.solve_seconds = started.elapsed().as_secs_f64();
    report.eigenvalues_start = eigenvalues_start.flatten();
    let samples = inversion.rows(&states, ends.q[0], &mut report)?;
    let info = GeneratorInfo {
        method: report.method.into(),
        boundary: report.boundary.clone(),
        residual: report.rms_residual,
        nodes: report.nodes as u64,
    };
    let table = FeedforwardTable::from_samples(scenario_name, identity, period, info, &samples);
    Ok(Generated { table, report })
}

/// The internal equilibria at the start and the end of the horizon and the internal dynamics
/// linearized there (index 0 start, 1 end).
struct Ends<const N: usize, const K: usize, const D: usize> {
    /// η1 of the equilibrium.
    eta: [Vector<K>; 2],
    /// Its configuration.
    q: [Vector<N>; 2],
    /// Its internal state z = (η1, 0).
    z: [Vector<D>; 2],
    /// ∂z'/∂z there.
    jacobian: [Matrix<D, D>; 2],
}

/// One generator run's fixed parts: the internal dynamics driven by the reference, and the
/// table grid t0 + i·period, i = 0..=steps.
struct Inversion<'a, Mdl, const N: usize, const L: usize, const M: usize, const K: usize> {
    dynamics: ZeroDynamics<'a, Mdl, N, L, M, K>,
    reference: Reference<M>,
    t0: f64,
    period: f64,
    steps: usize,
}

impl<Mdl, const N: usize, const L: usize, const M: usize, const K: usize>
    Inversion<'_, Mdl, N, L, M, K>
where
    Mdl: Model<N, L, M>,
{
    /// Time of grid row `i`.
    fn grid(&self, i: usize) -> f64 {
        self.t0 + i as f64 * self.period
    }

    /// The equilibria at y_ref(t0) (Newton from `q_rest`) and y_ref(t1) (from the first) and
    /// the Jacobians of the internal dynamics at rest there.
    fn ends<const D: usize>(
        &self,
        [t0, t1]: [f64; 2],
        q_rest: Vector<N>,
    ) -> Result<Ends<N, K, D>, FeedforwardError> {
        let rest_sample = |y: Vector<M>| [y, Vector::<M>::zeros(), Vector::<M>::zeros()];
        let y_start = self.reference.evaluate(t0)[0];
        let y_end = self.reference.evaluate(t1)[0];
        let failed = |which| move |source| FeedforwardError::Equilibrium { which, source };
        let (eta_a, q_a) = self
            .dynamics
            .equilibrium(&y_start, &q_rest)
            .map_err(failed("start"))?;
        let (eta_b, q_b) = self
            .dynamics
            .equilibrium(&y_end, &q_a)
            .map_err(failed("end"))?;
        let z_state = |eta: &Vector<K>| {
            let mut z = Vector::<D>::zeros();
            z.fixed_rows_mut::<K>(0).copy_from(eta);
            z
        };
        let (z_a, z_b) = (z_state(&eta_a), z_state(&eta_b));
        let a_start = self
            .dynamics
            .state_jacobian(&rest_sample(y_start), &z_a, &q_a)
            .map_err(failed("start"))?;
        let a_end = self
            .dynamics
            .state_jacobian(&rest_sample(y_end), &z_b, &q_b)
            .map_err(failed("end"))?;
        Ok(Ends {
            eta: [eta_a, eta_b],
            q: [q_a, q_b],
            z: [z_a, z_b],
            jacobian: [a_start, a_end],
        })
    }

    /// Minimum phase: the internal state by RK4 forward from the start equilibrium, its error
    /// estimated against a run at half the step.
    fn forward_states<const D: usize>(
        &self,
        ends: &Ends<N, K, D>,
    ) -> Result<(Vec<Vector<D>>, GeneratorReport), FeedforwardError> {
        let mut q_last = ends.q[0];
        let mut rate = |t: f64, z: &Vector<D>| {
            self.dynamics
                .rate(&reference_sample(&self.reference, t), z, &q_last)
                .map(|(dz, s)| {
                    q_last = s.q;
                    dz
                })
                .map_err(|e| (t, e))
        };
        let (t0, h, steps) = (self.t0, self.period, self.steps);
        let coarse = forward::rk4(&mut rate, t0, ends.z[0], h, steps, 1)
            .map_err(|(t, source)| FeedforwardError::Forward { t, source })?;
        let fine = forward::rk4(&mut rate, t0, ends.z[0], h, steps, 2)
            .map_err(|(t, source)| FeedforwardError::Forward { t, source })?;
        let error = coarse
            .iter()
            .zip(&fine)
            .map(|(c, f)| (c - f).amax() / (1.0 + f.amax()))
            .fold(0.0, f64::max);
        let report = GeneratorReport {
            method: FORWARD_METHOD,
            boundary: String::new(),
            rms_residual: error,
            newton_residual: 0.0,
            nodes: steps + 1,
            newton_iterations: 0,
            rate_evaluations: 12 * steps,
            solve_seconds: 0.0,
            eigenvalues_start: None,
            unstable: 0,
            max_gain_condition: 0.0,
            max_chart_condition: 0.0,
        };
        Ok((coarse, report))
    }

    /// Non-minimum phase: the internal state from the collocation BVP with the boundary
    /// conditions of `opts.boundary`, sampled on the grid.
    fn bvp_states<const D: usize>(
        &self,
        ends: &Ends<N, K, D>,
        split_a: &Splitting<D>,
        horizon: [f64; 2],
        opts: &GeneratorOptions,
        progress: &mut dyn FnMut(&bvp::Progress),
    ) -> Result<(Vec<Vector<D>>, GeneratorReport), FeedforwardError> {
        let split_b = Splitting::of(&ends.jacobian[1])
            .ok_or(FeedforwardError::NoSplitting { which: "end" })?;
        let ([ta, tb], bc) = boundary_conditions(opts.boundary, ends, split_a, &split_b, horizon);
        let intervals = ((tb - ta) / opts.initial_spacing).ceil().max(2.0) as usize;
        let mesh: Vec<f64> = (0..=intervals)
            .map(|i| ta + (tb - ta) * i as f64 / intervals as f64)
            .collect();
        let [z_a, z_b] = ends.z;
        let guess: Vec<Vector<D>> = mesh
            .iter()
            .map(|&t| {
                let w = ((t - ta) / (tb - ta)).clamp(0.0, 1.0);
                z_a * (1.0 - w) + z_b * w
            })
            .collect();
        let mut system = ServoBvp {
            dynamics: self.dynamics,
            reference: self.reference,
            q_last: ends.q[0],
        };
        let sol = bvp::solve(&mut system, &bc, mesh, guess, &opts.bvp, progress)?;
        let states = (0..=self.steps).map(|i| sol.eval(self.grid(i)).0).collect();
        let report = GeneratorReport {
            method: BVP_METHOD,
            boundary: opts.boundary.name(),
            rms_residual: sol.rms_residual,
            newton_residual: sol.newton_residual,
            nodes: sol.t.len(),
            newton_iterations: sol.newton_iterations,
            rate_evaluations: sol.rate_evaluations,
            solve_seconds: 0.0,
            eigenvalues_start: None,
            unstable: split_a.unstable,
            max_gain_condition: 0.0,
            max_chart_condition: 0.0,
        };
        Ok((states, report))
    }

    /// Table rows: the servo state of every internal state (Newton warm-started from the row
    /// before, the first from `q_start`), with the relative-degree checks; the largest
    /// condition numbers go into `report`.
    fn rows<const D: usize>(
        &self,
        states: &[Vector<D>],
        q_start: Vector<N>,
        report: &mut GeneratorReport,
    ) -> Result<Vec<TableSample<N, M, D>>, FeedforwardError> {
        let (model, coords) = (self.dynamics.model, &self.dynamics.coords);
        let mut samples: Vec<TableSample<N, M, D>> = Vec::with_capacity(states.len());
        let mut q_last = q_start;
        let mut previous: Option<(f64, f64, f64)> = None;
        for (i, z) in states.iter().enumerate() {
            let t = self.grid(i);
            let yref = reference_sample(&self.reference, t);
            let eta1 = z.fixed_rows::<K>(0).into_owned();
            let eta1_d = z.fixed_rows::<K>(K).into_owned();
            let s = self
                .dynamics
                .servo_state(&yref, &eta1, &eta1_d, &q_last, true)
                .map_err(|source| FeedforwardError::RelativeDegree { t, source })?;
            q_last = s.q;
            if let Some((t_before, chart_before, gain_before)) = previous {
                for (matrix, before, after) in [
                    ("S", gain_before, s.gain_determinant),
                    ("[G; h'; C]", chart_before, s.chart_determinant),
                ] {
                    if before * after <= 0.0 {
                        return Err(FeedforwardError::SingularCrossing {
                            matrix,
                            t_before,
                            t_after: t,
                            det_before: before,
                            det_after: after,
                        });
                    }
                }
            }
            previous = Some((t, s.chart_determinant, s.gain_determinant));
            report.max_gain_condition = report.max_gain_condition.max(s.gain_condition);
            report.max_chart_condition = report.max_chart_condition.max(s.chart_condition);
            let (e1, e2) = coords.eta(model, &s.q, &s.v);
            let mut eta = Vector::<D>::zeros();
            eta.fixed_rows_mut::<K>(0).copy_from(&e1);
            eta.fixed_rows_mut::<K>(K).copy_from(&e2);
            samples.push(TableSample {
                t,
                y: yref[0],
                dy: yref[1],
                ddy: yref[2],
                u_ff: s.u,
                q: s.q,
                v: s.v,
                eta,
            });
        }
        Ok(samples)
    }
}

/// The BVP's interval [t_a, t_b] and boundary conditions for `kind`: stable inversion on the
/// horizon (start on the unstable manifold's complement at the start, end on the stable
/// one's), or η1 pinned at both ends of the extended horizon.
fn boundary_conditions<const N: usize, const K: usize, const D: usize>(
    kind: BoundaryKind,
    ends: &Ends<N, K, D>,
    split_a: &Splitting<D>,
    split_b: &Splitting<D>,
    [t0, t1]: [f64; 2],
) -> ([f64; 2], BoundaryConditions<D>) {
    match kind {
        BoundaryKind::StableInversion => {
            let rows = |p: &Matrix<D, D>, rank, z: &Vector<D>| {
                row_basis(p, rank)
                    .into_iter()
                    .map(|row| BoundaryRow {
                        row,
                        value: row.dot(z),
                    })
                    .collect::<Vec<_>>()
            };
            let bc = BoundaryConditions {
                left: rows(&split_a.stable_projector, D - split_a.unstable, &ends.z[0]),
                right: rows(&split_b.unstable_projector, split_b.unstable, &ends.z[1]),
            };
            ([t0, t1], bc)
        }
        BoundaryKind::PinnedPosition { extension } => {
            let pins = |eta: &Vector<K>| {
                (0..K)
                    .map(|k| {
                        let mut row = Vector::<D>::zeros();
                        row[k] = 1.0;
                        BoundaryRow { row, value: eta[k] }
                    })
                    .collect::<Vec<_>>()
            };
            let bc = BoundaryConditions {
                left: pins(&ends.eta[0]),
                right: pins(&ends.eta[1]),
            };
            ([t0 - extension, t1 + extension], bc)
        }
    }
}
