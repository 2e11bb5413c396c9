//! A collocation solver for two-point boundary value problems z' = F(t, z), with separated
//! linear boundary conditions, for the non-minimum-phase inverse model (`docs/feedforward.md`).
//!
//! Discretization: 3-stage Lobatto IIIA collocation (Hermite–Simpson), the method of
//! `scipy.integrate.solve_bvp`, order 4 at the nodes, with a C¹ cubic Hermite interpolant. On
//! each interval [t_i, t_{i+1}], h = t_{i+1} − t_i,
//!
//! ```text
//! z_m = (z_i + z_{i+1})/2 + h/8 (f_i − f_{i+1}),   f_m = F(t_i + h/2, z_m)
//! R_i = z_{i+1} − z_i − h/6 (f_i + 4 f_m + f_{i+1}) = 0
//! ```
//!
//! Newton's method with a backtracking line search solves the nodal equations; the Jacobian is
//! block-bidiagonal with the boundary rows on top and at the bottom, so it is factored as a band
//! matrix ([`BandMatrix`]), O(n) work and memory. Blocks ∂F/∂z come from the system (forward
//! differences by default) at the nodes; the midpoint block is their mean. The factorization is
//! kept while it contracts the residual by 100 per iteration (simplified Newton) and refreshed
//! otherwise; a refined mesh starts from the previous mesh's nodal blocks, interpolated.
//!
//! Accuracy control as in scipy: the residual r(t) = (S'(t) − F(t, S(t))) / (1 + |F|) of the
//! interpolant S is integrated over each interval by 5-point Lobatto quadrature; its RMS must be
//! below `tol` on every interval, otherwise that interval is split (into as many parts as the
//! O(h³) residual asks for to reach tol/2) and Newton runs again from the interpolated previous
//! solution.

use funnelrt_shared::model::{Matrix, Vector};

use super::banded::{BandMatrix, SingularPivot};

/// A right-hand side z' = F(t, z) of dimension D.
pub trait BvpSystem<const D: usize> {
    /// Why F could not be evaluated.
    type Error;
    /// F(t, z).
    fn rate(&mut self, t: f64, z: &Vector<D>) -> Result<Vector<D>, Self::Error>;

    /// ∂F/∂z at (t, z), where `f` = F(t, z); with the number of F evaluations it took.
    /// Default: forward differences with step 1e-7 (1 + |z_j|).
    fn jacobian(
        &mut self,
        t: f64,
        z: &Vector<D>,
        f: &Vector<D>,
    ) -> Result<(Matrix<D, D>, usize), Self::Error> {
        let mut a = Matrix::<D, D>::zeros();
        for j in 0..D {
            let h = 1e-7 * (1.0 + z[j].abs());
            let mut zp = *z;
            zp[j] += h;
            let fp = self.rate(t, &zp)?;
            a.set_column(j, &((fp - f) / h));
        }
        Ok((a, D))
    }
}

/// One linear boundary condition `row · z = value` at one end.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoundaryRow<const D: usize> {
    /// Coefficients.
    pub row: Vector<D>,
    /// Prescribed value.
    pub value: f64,
}

/// Separated boundary conditions: `left` at the first node, `right` at the last;
/// `left.len() + right.len()` must equal D.
#[derive(Clone, Debug, PartialEq)]
pub struct BoundaryConditions<const D: usize> {
    /// Conditions on z(t_a).
    pub left: Vec<BoundaryRow<D>>,
    /// Conditions on z(t_b).
    pub right: Vec<BoundaryRow<D>>,
}

/// Solver settings.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BvpOptions {
    /// Bound on the RMS of the scaled residual on every interval (scipy's `tol`).
    pub tol: f64,
    /// Largest mesh (scipy's `max_nodes`).
    pub max_nodes: usize,
    /// Newton iterations per mesh.
    pub max_newton: usize,
    /// Mesh refinements.
    pub max_refinements: usize,
}

impl Default for BvpOptions {
    fn default() -> Self {
        Self {
            tol: 1e-8,
            max_nodes: 200_000,
            max_newton: 25,
            max_refinements: 20,
        }
    }
}

/// What the solver reports while it works (for a progress bar).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Progress {
    /// Mesh refinement round (0 = initial mesh).
    pub refinement: usize,
    /// Nodes of the current mesh.
    pub nodes: usize,
    /// Newton iteration on this mesh.
    pub newton_iteration: usize,
    /// Largest scaled collocation residual after this iteration.
    pub newton_residual: f64,
    /// Largest interval RMS residual of the current mesh (NaN until Newton has converged).
    pub rms_residual: f64,
}

/// A converged solution with its C¹ cubic interpolant.
#[derive(Clone, Debug, PartialEq)]
pub struct BvpSolution<const D: usize> {
    /// Mesh nodes (s), increasing.
    pub t: Vec<f64>,
    /// z at the nodes.
    pub z: Vec<Vector<D>>,
    /// F(t, z) at the nodes.
    pub f: Vec<Vector<D>>,
    /// Largest interval RMS of the scaled residual (below `tol` on success).
    pub rms_residual: f64,
    /// Largest scaled collocation residual |R_i| / (h (1 + |f_m|)) of the nodal equations.
    pub newton_residual: f64,
    /// Newton iterations over all meshes.
    pub newton_iterations: usize,
    /// Mesh refinements done.
    pub refinements: usize,
    /// Evaluations of F (including finite-difference Jacobians).
    pub rate_evaluations: usize,
}

/// Why the BVP could not be solved.
#[derive(Debug, thiserror::Error)]
pub enum BvpError<E: std::fmt::Display> {
    /// F failed at a point.
    #[error("right-hand side failed at t = {t:.6} s: {source}")]
    Rate {
        /// Time of the failing evaluation (s).
        t: f64,
        /// The system's error.
        source: E,
    },
    /// The boundary conditions do not number D.
    #[error("{left} left + {right} right boundary conditions, the state has dimension {dimension}")]
    BoundaryCount {
        /// Left conditions.
        left: usize,
        /// Right conditions.
        right: usize,
        /// D.
        dimension: usize,
    },
    /// The Newton matrix is singular (ill-posed boundary conditions or a bad mesh).
    #[error("Newton matrix singular: {0}")]
    Singular(SingularPivot),
    /// Newton's method did not converge on a mesh.
    #[error("Newton's method did not converge on {nodes} nodes (scaled residual {residual:.3e})")]
    NotConverged {
        /// Mesh size.
        nodes: usize,
        /// Last scaled residual.
        residual: f64,
    },
    /// The residual stayed above tol within the node or refinement budget.
    #[error(
        "residual {residual:.3e} still above tol = {tol:.1e} with {nodes} nodes (max_nodes or max_refinements reached)"
    )]
    Budget {
        /// Mesh size reached.
        nodes: usize,
        /// Largest interval RMS residual.
        residual: f64,
        /// Requested tolerance.
        tol: f64,
    },
}

/// Cubic Hermite value and derivative on [t0, t0 + h] at s = (t − t0)/h.
fn hermite<const D: usize>(
    s: f64,
    h: f64,
    z0: &Vector<D>,
    z1: &Vector<D>,
    f0: &Vector<D>,
    f1: &Vector<D>,
) -> (Vector<D>, Vector<D>) {
    let (s2, s3) = (s * s, s * s * s);
    let value = z0 * (2.0 * s3 - 3.0 * s2 + 1.0)
        + f0 * (h * (s3 - 2.0 * s2 + s))
        + z1 * (-2.0 * s3 + 3.0 * s2)
        + f1 * (h * (s3 - s2));
    let slope = (z1 - z0) * ((6.0 * s - 6.0 * s2) / h)
        + f0 * (3.0 * s2 - 4.0 * s + 1.0)
        + f1 * (3.0 * s2 - 2.0 * s);
    (value, slope)
}

impl<const D: usize> BvpSolution<D> {
    /// Index i of the interval [t_i, t_{i+1}] that holds t (clamped to the mesh).
    fn interval(&self, t: f64) -> usize {
        let n = self.t.len();
        self.t.partition_point(|&x| x <= t).clamp(1, n - 1) - 1
    }

    /// The interpolant S(t) and its derivative S'(t) (clamped outside the mesh).
    pub fn eval(&self, t: f64) -> (Vector<D>, Vector<D>) {
        let i = self.interval(t);
        let h = self.t[i + 1] - self.t[i];
        let s = ((t - self.t[i]) / h).clamp(0.0, 1.0);
        hermite(s, h, &self.z[i], &self.z[i + 1], &self.f[i], &self.f[i + 1])
    }
}

/// Working state of the solve: the system, the evaluation count and the nodal Jacobians of the
/// last fresh assembly with their mesh (a refined mesh starts from them, interpolated).
struct Collocation<'s, S, const D: usize> {
    sys: &'s mut S,
    evaluations: usize,
    prior: Option<(Vec<f64>, Vec<Matrix<D, D>>)>,
}

/// Linear interpolation of nodal Jacobians `a` on mesh `mesh` at time `t` (clamped).
fn interpolate_jacobian<const D: usize>(mesh: &[f64], a: &[Matrix<D, D>], t: f64) -> Matrix<D, D> {
    let n = mesh.len();
    let i = mesh.partition_point(|&x| x <= t).clamp(1, n - 1) - 1;
    let w = ((t - mesh[i]) / (mesh[i + 1] - mesh[i])).clamp(0.0, 1.0);
    a[i] * (1.0 - w) + a[i + 1] * w
}

/// Nodal residuals with what the Jacobian needs.
struct Residual<const D: usize> {
    /// Stacked [left BC; R_0 .. R_{n−1}; right BC].
    r: Vec<f64>,
    f: Vec<Vector<D>>,
    fm: Vec<Vector<D>>,
    /// Largest |R_i| / (h (1 + |f_m|)) and boundary residual.
    scaled: f64,
}

impl<S: BvpSystem<D>, const D: usize> Collocation<'_, S, D>
where
    S::Error: std::fmt::Display,
{
    fn rate(&mut self, t: f64, z: &Vector<D>) -> Result<Vector<D>, BvpError<S::Error>> {
        self.evaluations += 1;
        self.sys
            .rate(t, z)
            .map_err(|source| BvpError::Rate { t, source })
    }

    /// ∂F/∂z at (t, z) with F(t, z) = f.
    fn jacobian(
        &mut self,
        t: f64,
        z: &Vector<D>,
        f: &Vector<D>,
    ) -> Result<Matrix<D, D>, BvpError<S::Error>> {
        let (a, evaluations) = self
            .sys
            .jacobian(t, z, f)
            .map_err(|source| BvpError::Rate { t, source })?;
        self.evaluations += evaluations;
        Ok(a)
    }

    fn residual(
        &mut self,
        t: &[f64],
        z: &[Vector<D>],
        bc: &BoundaryConditions<D>,
    ) -> Result<Residual<D>, BvpError<S::Error>> {
        let n = t.len() - 1;
        let ra = bc.left.len();
        let mut r = vec![0.0; D * (n + 1)];
        let mut f = Vec::with_capacity(n + 1);
        let mut fm = Vec::with_capacity(n);
        let mut scaled = 0.0_f64;
        for (k, b) in bc.left.iter().enumerate() {
            r[k] = b.row.dot(&z[0]) - b.value;
            scaled = scaled.max(r[k].abs());
        }
        f.push(self.rate(t[0], &z[0])?);
        for i in 0..n {
            f.push(self.rate(t[i + 1], &z[i + 1])?);
            let h = t[i + 1] - t[i];
            let mid = (z[i] + z[i + 1]) * 0.5 + (f[i] - f[i + 1]) * (h / 8.0);
            let fmid = self.rate(t[i] + 0.5 * h, &mid)?;
            let res = z[i + 1] - z[i] - (f[i] + fmid * 4.0 + f[i + 1]) * (h / 6.0);
            for c in 0..D {
                r[ra + D * i + c] = res[c];
                scaled = scaled.max(res[c].abs() / (h * (1.0 + fmid[c].abs())));
            }
            fm.push(fmid);
        }
        for (k, b) in bc.right.iter().enumerate() {
            let v = b.row.dot(&z[n]) - b.value;
            r[ra + D * n + k] = v;
            scaled = scaled.max(v.abs());
        }
        Ok(Residual { r, f, fm, scaled })
    }

    /// Assembles the Newton matrix of the nodal equations into `band`, with nodal Jacobians
    /// from the system (`interpolated = false`, remembered for the next mesh) or interpolated
    /// from the previous mesh's (`true`, no evaluation of F).
    fn assemble(
        &mut self,
        t: &[f64],
        z: &[Vector<D>],
        res: &Residual<D>,
        bc: &BoundaryConditions<D>,
        band: &mut BandMatrix,
        interpolated: bool,
    ) -> Result<(), BvpError<S::Error>> {
        let jacobians: Vec<Matrix<D, D>> = match (&self.prior, interpolated) {
            (Some((mesh, a)), true) => t
                .iter()
                .map(|&ti| interpolate_jacobian(mesh, a, ti))
                .collect(),
            _ => {
                let mut a = Vec::with_capacity(t.len());
                for i in 0..t.len() {
                    a.push(self.jacobian(t[i], &z[i], &res.f[i])?);
                }
                self.prior = Some((t.to_vec(), a.clone()));
                a
            }
        };
        let n = t.len() - 1;
        let ra = bc.left.len();
        band.clear();
        for (k, b) in bc.left.iter().enumerate() {
            for c in 0..D {
                band.add(k, c, b.row[c]);
            }
        }
        let eye = Matrix::<D, D>::identity();
        for i in 0..n {
            let (a_i, a_next) = (jacobians[i], jacobians[i + 1]);
            let h = t[i + 1] - t[i];
            // The midpoint Jacobian is the mean of the nodal ones: an O(h) error in the Newton
            // matrix only, which slows convergence slightly but not the converged solution.
            let a_m = (a_i + a_next) * 0.5;
            let left = -eye - (a_i + a_m * (eye * 0.5 + a_i * (h / 8.0)) * 4.0) * (h / 6.0);
            let right = eye - (a_next + a_m * (eye * 0.5 - a_next * (h / 8.0)) * 4.0) * (h / 6.0);
            for rr in 0..D {
                for c in 0..D {
                    band.add(ra + D * i + rr, D * i + c, left[(rr, c)]);
                    band.add(ra + D * i + rr, D * (i + 1) + c, right[(rr, c)]);
                }
            }
        }
        for (k, b) in bc.right.iter().enumerate() {
            for c in 0..D {
                band.add(ra + D * n + k, D * n + c, b.row[c]);
            }
        }
        Ok(())
    }

    /// Newton on a fixed mesh; returns the converged nodal values and their residual data.
    #[allow(clippy::too_many_arguments)] // private helper: the solve loop's state, spelled out
    fn newton(
        &mut self,
        t: &[f64],
        mut z: Vec<Vector<D>>,
        bc: &BoundaryConditions<D>,
        opts: &BvpOptions,
        refinement: usize,
        iterations: &mut usize,
        progress: &mut dyn FnMut(&Progress),
    ) -> Result<(Vec<Vector<D>>, Residual<D>), BvpError<S::Error>> {
        let n = t.len() - 1;
        let ra = bc.left.len();
        let kl = ra + D - 1;
        let ku = (2 * D - 1 - ra).max(D - 1);
        let mut band = BandMatrix::zeros(D * (n + 1), kl, ku);
        let mut pivots = Vec::with_capacity(D * (n + 1));
        let mut res = self.residual(t, &z, bc)?;
        // Simplified Newton: the factored Jacobian is kept while it contracts the residual by
        // 100 per iteration, and refreshed otherwise. On a refined mesh the first one is
        // interpolated from the previous mesh (the solution moved by the discretization error
        // only); it counts as stale, so a step it cannot make descend refreshes it.
        let mut fresh = false;
        let mut have_jacobian = false;
        let mut interpolate = self.prior.is_some();
        for it in 0..opts.max_newton {
            if !have_jacobian {
                self.assemble(t, &z, &res, bc, &mut band, interpolate)?;
                band.factor(&mut pivots).map_err(BvpError::Singular)?;
                have_jacobian = true;
                fresh = !interpolate;
                interpolate = false;
            }
            *iterations += 1;
            let mut step: Vec<f64> = res.r.iter().map(|x| -x).collect();
            band.solve(&pivots, &mut step);
            let norm0 = res.r.iter().map(|x| x * x).sum::<f64>();
            let mut alpha = 1.0;
            let (new_z, new_res, norm) = loop {
                let trial: Vec<Vector<D>> = z
                    .iter()
                    .enumerate()
                    .map(|(i, zi)| {
                        zi + Vector::<D>::from_column_slice(&step[D * i..D * (i + 1)]) * alpha
                    })
                    .collect();
                let trial_res = self.residual(t, &trial, bc)?;
                let norm = trial_res.r.iter().map(|x| x * x).sum::<f64>();
                if norm <= norm0 || alpha < 1e-3 || !fresh {
                    break (trial, trial_res, norm);
                }
                alpha *= 0.5;
            };
            if norm > norm0 && !fresh {
                // A stale Jacobian that no longer descends: refresh it and retry from here.
                have_jacobian = false;
                continue;
            }
            let change = step
                .chunks_exact(D)
                .zip(&z)
                .map(|(s, zi)| {
                    s.iter()
                        .zip(zi.iter())
                        .map(|(d, x)| (alpha * d).abs() / (1.0 + x.abs()))
                        .fold(0.0, f64::max)
                })
                .fold(0.0, f64::max);
            z = new_z;
            res = new_res;
            fresh = false;
            if norm > 1e-4 * norm0 {
                have_jacobian = false;
            }
            progress(&Progress {
                refinement,
                nodes: n + 1,
                newton_iteration: it + 1,
                newton_residual: res.scaled,
                rms_residual: f64::NAN,
            });
            // Converged when the step no longer changes z, or when the collocation residual is
            // 1e-4 of the interval tolerance (the nodal equations then hold far below what the
            // accuracy control measures; the reported residual is the one reached).
            if change < 1e-13 || res.scaled < (1e-4 * opts.tol).max(1e-14) {
                return Ok((z, res));
            }
        }
        if res.scaled < 1e-3 * opts.tol {
            return Ok((z, res));
        }
        Err(BvpError::NotConverged {
            nodes: n + 1,
            residual: res.scaled,
        })
    }

    /// RMS of the scaled residual of the interpolant on each interval (5-point Lobatto).
    fn rms_residuals(
        &mut self,
        t: &[f64],
        z: &[Vector<D>],
        res: &Residual<D>,
    ) -> Result<Vec<f64>, BvpError<S::Error>> {
        let n = t.len() - 1;
        let off = (3.0_f64 / 7.0).sqrt();
        let mut rms = Vec::with_capacity(n);
        for i in 0..n {
            let h = t[i + 1] - t[i];
            let mut sum_outer = 0.0;
            for s in [0.5 * (1.0 - off), 0.5 * (1.0 + off)] {
                let (val, slope) = hermite(s, h, &z[i], &z[i + 1], &res.f[i], &res.f[i + 1]);
                let fv = self.rate(t[i] + s * h, &val)?;
                for c in 0..D {
                    let r = (slope[c] - fv[c]) / (1.0 + fv[c].abs());
                    sum_outer += r * r;
                }
            }
            let (_, slope) = hermite(0.5, h, &z[i], &z[i + 1], &res.f[i], &res.f[i + 1]);
            let mut sum_mid = 0.0;
            for c in 0..D {
                let r = (slope[c] - res.fm[i][c]) / (1.0 + res.fm[i][c].abs());
                sum_mid += r * r;
            }
            rms.push((0.5 * (32.0 / 45.0 * sum_mid + 49.0 / 90.0 * sum_outer)).sqrt());
        }
        Ok(rms)
    }
}

/// Solves z' = F(t, z) with the boundary conditions `bc` on the initial mesh `t` (increasing,
/// at least two nodes) from the initial guess `z` (one value per node), refining the mesh until
/// every interval's RMS residual is below `opts.tol`.
pub fn solve<S, const D: usize>(
    sys: &mut S,
    bc: &BoundaryConditions<D>,
    mut t: Vec<f64>,
    mut z: Vec<Vector<D>>,
    opts: &BvpOptions,
    progress: &mut dyn FnMut(&Progress),
) -> Result<BvpSolution<D>, BvpError<S::Error>>
where
    S: BvpSystem<D>,
    S::Error: std::fmt::Display,
{
    if bc.left.len() + bc.right.len() != D {
        return Err(BvpError::BoundaryCount {
            left: bc.left.len(),
            right: bc.right.len(),
            dimension: D,
        });
    }
    assert!(t.len() >= 2 && t.len() == z.len(), "mesh and guess");
    let mut col = Collocation {
        sys,
        evaluations: 0,
        prior: None,
    };
    let mut iterations = 0;
    for refinement in 0..=opts.max_refinements {
        let (zn, res) = col.newton(&t, z, bc, opts, refinement, &mut iterations, progress)?;
        let rms = col.rms_residuals(&t, &zn, &res)?;
        let worst = rms.iter().copied().fold(0.0, f64::max);
        progress(&Progress {
            refinement,
            nodes: t.len(),
            newton_iteration: 0,
            newton_residual: res.scaled,
            rms_residual: worst,
        });
        let solution = BvpSolution {
            t: t.clone(),
            z: zn,
            f: res.f.clone(),
            rms_residual: worst,
            newton_residual: res.scaled,
            newton_iterations: iterations,
            refinements: refinement,
            rate_evaluations: col.evaluations,
        };
        if worst <= opts.tol {
            return Ok(solution);
        }
        // Split intervals whose residual is too large into m equal parts, m from the residual's
        // order: the interpolant's derivative error is O(h³), so m = ⌈(rms / (tol/2))^(1/3)⌉
        // aims at half the tolerance (scipy inserts one or two nodes per round instead and
        // needs more rounds).
        let mut new_t = Vec::with_capacity(t.len() * 2);
        for i in 0..t.len() - 1 {
            new_t.push(t[i]);
            if rms[i] > opts.tol {
                let parts = ((rms[i] / (0.5 * opts.tol)).cbrt().ceil() as usize).clamp(2, 50);
                let h = t[i + 1] - t[i];
                new_t.extend((1..parts).map(|j| t[i] + h * j as f64 / parts as f64));
            }
        }
        new_t.push(*t.last().expect("two nodes"));
        if new_t.len() > opts.max_nodes || refinement == opts.max_refinements {
            return Err(BvpError::Budget {
                nodes: t.len(),
                residual: worst,
                tol: opts.tol,
            });
        }
        z = new_t.iter().map(|&ti| solution.eval(ti).0).collect();
        t = new_t;
    }
    unreachable!("the loop returns on its last round")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// z'' = λ² z on [0, 1] with z(0) = 1, z(1) = 0: z = sinh(λ(1 − t)) / sinh(λ).
    struct Saddle(f64);
    impl BvpSystem<2> for Saddle {
        type Error = std::convert::Infallible;
        fn rate(&mut self, _t: f64, z: &Vector<2>) -> Result<Vector<2>, Self::Error> {
            Ok(Vector::<2>::new(z[1], self.0 * self.0 * z[0]))
        }
    }

    fn saddle_bc() -> BoundaryConditions<2> {
        BoundaryConditions {
            left: vec![BoundaryRow {
                row: Vector::<2>::new(1.0, 0.0),
                value: 1.0,
            }],
            right: vec![BoundaryRow {
                row: Vector::<2>::new(1.0, 0.0),
                value: 0.0,
            }],
        }
    }

    fn max_error(sol: &BvpSolution<2>, lambda: f64) -> f64 {
        sol.t
            .iter()
            .zip(&sol.z)
            .map(|(&t, z)| (z[0] - (lambda * (1.0 - t)).sinh() / lambda.sinh()).abs())
            .fold(0.0, f64::max)
    }

    #[test]
    fn hermite_simpson_is_fourth_order_on_a_linear_saddle() {
        let lambda = 10.0;
        let errors: Vec<f64> = [20, 40, 80]
            .iter()
            .map(|&n| {
                let t: Vec<f64> = (0..=n).map(|i| i as f64 / n as f64).collect();
                let z = vec![Vector::<2>::zeros(); n + 1];
                let opts = BvpOptions {
                    tol: 1.0, // no refinement: the order of the fixed mesh is measured
                    ..Default::default()
                };
                let sol =
                    solve(&mut Saddle(lambda), &saddle_bc(), t, z, &opts, &mut |_| {}).unwrap();
                max_error(&sol, lambda)
            })
            .collect();
        for w in errors.windows(2) {
            let order = (w[0] / w[1]).log2();
            assert!(
                (3.7..4.3).contains(&order),
                "observed order {order} ({errors:?})"
            );
        }
    }

    #[test]
    fn mesh_refinement_reaches_the_requested_residual_and_the_exact_solution() {
        let lambda = 30.0;
        let t: Vec<f64> = (0..=10).map(|i| i as f64 / 10.0).collect();
        let z = vec![Vector::<2>::zeros(); 11];
        let opts = BvpOptions {
            tol: 1e-8,
            ..Default::default()
        };
        let sol = solve(&mut Saddle(lambda), &saddle_bc(), t, z, &opts, &mut |_| {}).unwrap();
        assert!(sol.rms_residual <= 1e-8, "{}", sol.rms_residual);
        assert!(sol.refinements > 0);
        let err = max_error(&sol, lambda);
        assert!(err < 1e-7, "error {err} with {} nodes", sol.t.len());
    }
}
