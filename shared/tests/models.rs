//! The benchmark models checked against independent computations: every analytic derivative
//! against central finite differences, the Coriolis forces against Lagrange's equations built
//! from finite differences of M(q), the loop closure of the assembled rest configuration, and
//! the zero-dynamics eigenvalues of `docs/benchmark-systems.md`.

use std::path::PathBuf;

use funnelrt_shared::model::dynamics::{AffineDynamics, StateTerms, constrained_acceleration};
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::model::linalg::solve_vector;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::scenario::{Scenario, System};
use nalgebra::Complex;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn fivebar() -> (funnelrt_shared::model::fivebar::FiveBar, Vector<5>) {
    match scenario("b-nominal.toml").system {
        System::FiveBar { model, rest, .. } => (model, rest),
        _ => unreachable!(),
    }
}

fn car(file: &str) -> funnelrt_shared::model::car::Car {
    match scenario(file).system {
        System::Car { model, .. } => model,
        _ => unreachable!(),
    }
}

/// Central difference of a vector function along direction `dir`.
fn directional<const N: usize, const R: usize>(
    f: impl Fn(&Vector<N>) -> Vector<R>,
    q: &Vector<N>,
    dir: &Vector<N>,
) -> Vector<R> {
    let h = 1e-6;
    (f(&(q + dir * h)) - f(&(q - dir * h))) / (2.0 * h)
}

/// Checks G, h', (Gv)'v, (h'v)'v and f against finite differences at (q, v).
fn check_derivatives<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    q: &Vector<N>,
    v: &Vector<N>,
) {
    let tol = 1e-7;
    let g = |q: &Vector<N>| {
        let mut out = Vector::<L>::zeros();
        model.constraints(q, &mut out);
        out
    };
    let h = |q: &Vector<N>| {
        let mut out = Vector::<M>::zeros();
        model.output(q, &mut out);
        out
    };
    let g_jac = |q: &Vector<N>| {
        let mut out = Matrix::<L, N>::zeros();
        model.constraint_jacobian(q, &mut out);
        out
    };
    let h_jac = |q: &Vector<N>| {
        let mut out = Matrix::<M, N>::zeros();
        model.output_jacobian(q, &mut out);
        out
    };
    for i in 0..N {
        let e = Vector::<N>::from_fn(|r, _| if r == i { 1.0 } else { 0.0 });
        assert!(
            (directional(g, q, &e) - g_jac(q).column(i)).norm() < tol,
            "G column {i}"
        );
        assert!(
            (directional(h, q, &e) - h_jac(q).column(i)).norm() < tol,
            "h' column {i}"
        );
    }
    let mut g_curv = Vector::<L>::zeros();
    let mut h_curv = Vector::<M>::zeros();
    model.constraint_curvature(q, v, &mut g_curv);
    model.output_curvature(q, v, &mut h_curv);
    assert!(
        (directional(|q| g_jac(q) * v, q, v) - g_curv).norm() < tol,
        "(Gv)'v"
    );
    assert!(
        (directional(|q| h_jac(q) * v, q, v) - h_curv).norm() < tol,
        "(h'v)'v"
    );

    // Lagrange: f(q, v) = −(Σ_j ∂M/∂q_j v_j) v + ½ ∂(vᵀ M v)/∂q − ∂V/∂q − D(v) with the
    // potential V = energy(q, 0) and the dissipative part D(v) = f(q, 0) + ∂V/∂q − f(q, v)|_{M-part}.
    let mass = |q: &Vector<N>| {
        let mut out = Matrix::<N, N>::zeros();
        model.mass_matrix(q, &mut out);
        out
    };
    let hstep = 1e-6;
    let dm_v = (mass(&(q + v * hstep)) - mass(&(q - v * hstep))) / (2.0 * hstep);
    let mut grad_kin = Vector::<N>::zeros();
    let mut grad_pot = Vector::<N>::zeros();
    let zero = Vector::<N>::zeros();
    for i in 0..N {
        let mut qp = *q;
        let mut qm = *q;
        qp[i] += hstep;
        qm[i] -= hstep;
        grad_kin[i] = 0.5 * (v.dot(&(mass(&qp) * v)) - v.dot(&(mass(&qm) * v))) / (2.0 * hstep);
        grad_pot[i] = (model.energy(&qp, &zero) - model.energy(&qm, &zero)) / (2.0 * hstep);
    }
    let mut f = Vector::<N>::zeros();
    let mut f_static = Vector::<N>::zeros();
    model.forces(q, v, &mut f);
    model.forces(q, &zero, &mut f_static);
    assert!(
        (f_static + grad_pot).norm() < 1e-7,
        "static forces are −∂V/∂q"
    );
    let mass_matrix = mass(q);
    assert!(mass_matrix.cholesky().is_some(), "M positive definite");
    assert!(
        (mass_matrix - mass_matrix.transpose()).norm() < 1e-15,
        "M symmetric"
    );
    // Kinetic energy of the model equals ½ vᵀ M v.
    let kinetic = model.energy(q, v) - model.energy(q, &zero);
    assert!((kinetic - 0.5 * v.dot(&(mass_matrix * v))).abs() < 1e-12);
    let gyroscopic = -dm_v * v + grad_kin;
    let dissipative = f - f_static - gyroscopic;
    // Dampers are linear in v and do no work on a motion they oppose.
    assert!(dissipative.dot(v) <= 1e-9, "dampers dissipate");
    let mut f_half = Vector::<N>::zeros();
    model.forces(q, &(v * 0.5), &mut f_half);
    let gyro_half = gyroscopic * 0.25;
    assert!(
        ((f_half - f_static - gyro_half) - dissipative * 0.5).norm() < 1e-7,
        "Coriolis terms"
    );
}

#[test]
fn fivebar_derivatives_and_forces_agree_with_finite_differences() {
    let (model, q0) = fivebar();
    let v = Vector::<5>::new(0.7, -1.1, 0.4, 1.9, -2.3);
    check_derivatives(&model, &q0, &v);
    let q = q0 + Vector::<5>::new(0.1, -0.05, 0.2, 0.07, -0.3);
    check_derivatives(&model, &q, &v);
}

/// Gravity enters the five-bar's forces through the precomputed levers: with g ≠ 0 the
/// static forces must still be −∂V/∂q of the potential summed from the bodies' positions.
#[test]
fn fivebar_in_a_vertical_plane_has_forces_that_agree_with_its_potential() {
    let (nominal, q0) = fivebar();
    let mut params = nominal.params;
    params.g = 9.81;
    let model = FiveBar::new(params, nominal.delta0).unwrap();
    let q = q0 + Vector::<5>::new(0.1, -0.05, 0.2, 0.07, -0.3);
    check_derivatives(&model, &q, &Vector::<5>::new(0.7, -1.1, 0.4, 1.9, -2.3));
}

/// The five-bar's one-pass `dynamics_terms` (one sin/cos per angle) equals its separate
/// evaluations to the last bit, and the plant's `constrained_acceleration` equals
/// `AffineDynamics` to round-off.
#[test]
fn fivebar_dynamics_terms_equal_the_separate_evaluations() {
    let (model, q0) = fivebar();
    let q = q0 + Vector::<5>::new(0.1, -0.05, 0.2, 0.07, -0.3);
    let v = Vector::<5>::new(0.7, -1.1, 0.4, 1.9, -2.3);
    let (mut m1, mut f1, mut g1, mut c1) = (
        Matrix::<5, 5>::zeros(),
        Vector::<5>::zeros(),
        Matrix::<2, 5>::zeros(),
        Vector::<2>::zeros(),
    );
    model.dynamics_terms(&q, &v, &mut m1, &mut f1, &mut g1, &mut c1);
    let (mut m2, mut f2, mut g2, mut c2) = (m1 * 0.0, f1 * 0.0, g1 * 0.0, c1 * 0.0);
    model.mass_matrix(&q, &mut m2);
    model.forces(&q, &v, &mut f2);
    model.constraint_jacobian(&q, &mut g2);
    model.constraint_curvature(&q, &v, &mut c2);
    assert_eq!((m1, f1, g1, c1), (m2, f2, g2, c2));
    let u = Vector::<2>::new(0.03, -0.02);
    let f_ext = Vector::<5>::new(0.01, 0.0, 0.0, 0.0, 0.0);
    let affine = AffineDynamics::evaluate(&model, &q, &v, &f_ext)
        .unwrap()
        .acceleration(&u);
    let direct = constrained_acceleration(&model, &q, &v, &u, &f_ext).unwrap();
    assert!(
        (affine - direct).norm() < 1e-13 * affine.norm(),
        "{affine} vs {direct}"
    );
}

/// `AffineDynamics::from_terms_into` gives, in storage that held another state's dynamics and
/// factors, the dynamics and the constrained response of a fresh `from_terms_factored` bit for
/// bit (nothing of the earlier state is left over), and refuses a mass matrix that is not
/// positive definite.
#[test]
fn dynamics_written_into_used_storage_equal_a_fresh_evaluation_bit_for_bit() {
    let (model, q0) = fivebar();
    let first = q0 + Vector::<5>::new(-0.2, 0.1, 0.05, -0.1, 0.4);
    let q = q0 + Vector::<5>::new(0.1, -0.05, 0.2, 0.07, -0.3);
    let v = Vector::<5>::new(0.7, -1.1, 0.4, 1.9, -2.3);
    let f_ext = Vector::<5>::new(0.01, 0.0, -0.02, 0.0, 0.005);
    let (mut out, mut factors) =
        AffineDynamics::from_terms_factored(&StateTerms::of(&model, &first, &-v), &f_ext)
            .expect("regular");
    let terms = StateTerms::of(&model, &q, &v);
    AffineDynamics::from_terms_into(&terms, &f_ext, &mut out, &mut factors).expect("regular");
    let (fresh, fresh_factors) = AffineDynamics::from_terms_factored(&terms, &f_ext).unwrap();
    assert_eq!(out, fresh);
    let force = Vector::<5>::new(0.0, 0.0, 0.0, 0.0, 1.0);
    assert_eq!(
        factors.constrained_response(&force),
        fresh_factors.constrained_response(&force)
    );
    let mut singular = terms;
    singular.mass[(4, 4)] = -1.0;
    assert!(AffineDynamics::from_terms_into(&singular, &f_ext, &mut out, &mut factors).is_err());
}

/// The five-bar's one-pass `state_terms` equals its separate evaluations to the last bit
/// (what the law reads from it is what the single methods give).
#[test]
fn fivebar_state_terms_equal_the_separate_evaluations() {
    let (model, q0) = fivebar();
    let q = q0 + Vector::<5>::new(0.1, -0.05, 0.2, 0.07, -0.3);
    let v = Vector::<5>::new(0.7, -1.1, 0.4, 1.9, -2.3);
    let terms = StateTerms::of(&model, &q, &v);
    let mut separate = StateTerms::zeros();
    model.mass_matrix(&q, &mut separate.mass);
    model.forces(&q, &v, &mut separate.forces);
    model.constraint_jacobian(&q, &mut separate.constraint_jacobian);
    model.constraint_curvature(&q, &v, &mut separate.constraint_curvature);
    model.input_matrix(&q, &mut separate.input);
    model.output_jacobian(&q, &mut separate.output_jacobian);
    model.output_curvature(&q, &v, &mut separate.output_curvature);
    model.mass_rate_times_v(&q, &v, &mut separate.mass_rate_times_v);
    let partials = terms.momentum_rate_partials.expect("the five-bar has them");
    separate.momentum_rate_partials = Some(partials);
    assert_eq!(terms, separate);
    let a = Vector::<5>::new(-3.0, 5.5, 12.0, -7.5, 20.0);
    let mut rate = Vector::<5>::zeros();
    model.free_momentum_rate_derivative(&q, &v, &a, &mut rate);
    assert_eq!(partials.rate(&a), rate);
}

/// With a selection of rows the five-bar's `state_terms` gives the full evaluation's numbers in
/// those rows, bit for bit, zero in the others, and every other term unchanged: a law that
/// reads Ṁ[v] v and the momentum-rate partials through a momentum selector gets what it got
/// from the full evaluation.
#[test]
fn fivebar_state_terms_for_selected_rows_equal_the_full_ones_in_those_rows() {
    let (model, q0) = fivebar();
    let q = q0 + Vector::<5>::new(0.1, -0.05, 0.2, 0.07, -0.3);
    let v = Vector::<5>::new(0.7, -1.1, 0.4, 1.9, -2.3);
    let full = StateTerms::of(&model, &q, &v);
    let full_partials = full.momentum_rate_partials.expect("the five-bar has them");
    for rows in [
        [false, false, false, false, true],
        [false, false, false, true, false],
        [true, false, true, false, true],
        [false; 5],
    ] {
        let selected = StateTerms::of_rows(&model, &q, &v, rows);
        let partials = selected
            .momentum_rate_partials
            .expect("the five-bar has them");
        for i in 0..5 {
            let (want_rate, want_drift, want_row) = if rows[i] {
                (
                    full.mass_rate_times_v[i],
                    full_partials.drift[i],
                    full_partials.velocity_jacobian.row(i).into_owned(),
                )
            } else {
                (0.0, 0.0, Matrix::<1, 5>::zeros())
            };
            assert_eq!(selected.mass_rate_times_v[i].to_bits(), want_rate.to_bits());
            assert_eq!(partials.drift[i].to_bits(), want_drift.to_bits());
            assert_eq!(
                partials.velocity_jacobian.row(i),
                want_row,
                "row {i} of {rows:?}"
            );
        }
        let mut rest = selected;
        rest.mass_rate_times_v = full.mass_rate_times_v;
        rest.momentum_rate_partials = full.momentum_rate_partials;
        rest.momentum_rows = full.momentum_rows;
        assert_eq!(rest, full, "the other terms do not depend on the rows");
        // Storage that held the full evaluation (every row of the partials non-zero) gives the
        // same: the partials are written whole, the unselected rows set to zero.
        let mut reused = full;
        reused.momentum_rows = rows;
        model.state_terms(&q, &v, &mut reused);
        assert_eq!(
            reused.momentum_rate_partials, selected.momentum_rate_partials,
            "{rows:?}"
        );
    }
}

/// p(q, v) = Ṁ[v] v + f(q, v) from the model's closed forms, against finite differences:
/// Ṁ[v] v against a central difference of M(q) along v, and the rate of p along (v, a)
/// against a central difference of p in time along the trajectory q' = v, v' = a.
fn check_momentum_rates(model: &FiveBar, q: &Vector<5>, v: &Vector<5>, a: &Vector<5>) {
    let mass = |q: &Vector<5>| {
        let mut m = Matrix::<5, 5>::zeros();
        model.mass_matrix(q, &mut m);
        m
    };
    let h = 1e-6;
    let fd_mass_rate = (mass(&(q + v * h)) - mass(&(q - v * h))) / (2.0 * h) * v;
    let mut mass_rate = Vector::<5>::zeros();
    model.mass_rate_times_v(q, v, &mut mass_rate);
    assert!(
        (mass_rate - fd_mass_rate).norm() < 1e-8 * (1.0 + fd_mass_rate.norm()),
        "Ṁ v = {mass_rate} against {fd_mass_rate}"
    );
    let p = |q: &Vector<5>, v: &Vector<5>| {
        let (mut r, mut f) = (Vector::<5>::zeros(), Vector::<5>::zeros());
        model.mass_rate_times_v(q, v, &mut r);
        model.forces(q, v, &mut f);
        r + f
    };
    let fd_rate = (p(&(q + v * h), &(v + a * h)) - p(&(q - v * h), &(v - a * h))) / (2.0 * h);
    let mut rate = Vector::<5>::zeros();
    model.free_momentum_rate_derivative(q, v, a, &mut rate);
    assert!(
        (rate - fd_rate).norm() < 1e-7 * (1.0 + fd_rate.norm()),
        "p' = {rate} against {fd_rate}"
    );
}

#[test]
fn fivebar_momentum_rates_agree_with_finite_differences() {
    let (nominal, q0) = fivebar();
    let q = q0 + Vector::<5>::new(0.1, -0.05, 0.2, 0.07, -0.3);
    let v = Vector::<5>::new(0.7, -1.1, 0.4, 1.9, -2.3);
    let a = Vector::<5>::new(-3.0, 5.5, 12.0, -7.5, 20.0);
    check_momentum_rates(&nominal, &q, &v, &a);
    check_momentum_rates(&nominal, &q0, &(v * 0.01), &a);
    let mut params = nominal.params;
    params.g = 9.81;
    let vertical = FiveBar::new(params, nominal.delta0).unwrap();
    check_momentum_rates(&vertical, &q, &v, &a);
}

#[test]
fn car_derivatives_and_forces_agree_with_finite_differences() {
    let model = car("a2.toml");
    check_derivatives(
        &model,
        &Vector::<2>::new(0.3, -0.2),
        &Vector::<2>::new(1.5, -0.4),
    );
}

#[test]
fn fivebar_rest_configuration_closes_the_loop_and_matches_the_benchmark() {
    let (model, q0) = fivebar();
    let mut g = Vector::<2>::zeros();
    model.constraints(&q0, &mut g);
    assert!(g.norm() < 1e-12, "loop closure at q0: {}", g.norm());
    let expected = [
        2.073474820,
        1.068117833,
        0.667422694,
        2.474169960,
        std::f64::consts::FRAC_PI_2,
    ];
    for (i, e) in expected.iter().enumerate() {
        assert!((q0[i] - e).abs() < 1e-8, "q0[{i}] = {} vs {e}", q0[i]);
    }
    assert!(
        (model.delta0 - (-0.903373633)).abs() < 1e-8,
        "delta0 = {}",
        model.delta0
    );
    let tip = model.tip(&q0);
    assert!(
        (tip.x - 0.0).abs() < 1e-12 && (tip.y - 0.48).abs() < 1e-12,
        "T0 = {tip}"
    );
}

fn eigenvalues_2x2(a: &Matrix<2, 2>) -> [Complex<f64>; 2] {
    let tr = a.trace();
    let det = a.determinant();
    let disc = Complex::new(tr * tr / 4.0 - det, 0.0).sqrt();
    [
        Complex::new(tr / 2.0, 0.0) + disc,
        Complex::new(tr / 2.0, 0.0) - disc,
    ]
}

/// Zero dynamics of a model with one internal degree of freedom, parametrized by the coordinate
/// `free`: the output is held at y0, z = q[free] evolves as z'' = F(z, z'). Returns the
/// eigenvalues of the linearization at (z0, 0).
fn zero_dynamics_eigenvalues<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    q0: &Vector<N>,
    free: usize,
) -> [Complex<f64>; 2] {
    assert_eq!(L + M + 1, N, "one internal degree of freedom");
    let mut y0 = Vector::<M>::zeros();
    model.output(q0, &mut y0);
    // Rows of the constraint system [g; h − y0; q_free − z] and its Jacobian.
    let system = |q: &Vector<N>, z: f64| {
        let mut g = Vector::<L>::zeros();
        let mut h = Vector::<M>::zeros();
        let mut gj = Matrix::<L, N>::zeros();
        let mut hj = Matrix::<M, N>::zeros();
        model.constraints(q, &mut g);
        model.output(q, &mut h);
        model.constraint_jacobian(q, &mut gj);
        model.output_jacobian(q, &mut hj);
        let mut r = Vector::<N>::zeros();
        let mut jac = Matrix::<N, N>::zeros();
        for i in 0..L {
            r[i] = g[i];
            jac.set_row(i, &gj.row(i));
        }
        for i in 0..M {
            r[L + i] = h[i] - y0[i];
            jac.set_row(L + i, &hj.row(i));
        }
        r[N - 1] = q[free] - z;
        jac[(N - 1, free)] = 1.0;
        (r, jac)
    };
    // (z, z') -> (z', z'') on the zero-dynamics manifold.
    let rhs = |z: f64, zd: f64| -> [f64; 2] {
        let mut q = *q0;
        for _ in 0..30 {
            let (r, jac) = system(&q, z);
            q -= solve_vector(&jac, &r).expect("regular");
        }
        let (_, jac) = system(&q, z);
        let mut vrhs = Vector::<N>::zeros();
        vrhs[N - 1] = zd;
        let v = solve_vector(&jac, &vrhs).expect("regular");
        let dyn_ = AffineDynamics::evaluate(model, &q, &v, &Vector::<N>::zeros()).expect("regular");
        let u = dyn_
            .servo_input(&Vector::<M>::zeros())
            .expect("S invertible");
        [zd, dyn_.acceleration(&u)[free]]
    };
    let h = 1e-6;
    let z0 = q0[free];
    let dz = |i: usize| {
        let (p, m) = if i == 0 {
            (rhs(z0 + h, 0.0), rhs(z0 - h, 0.0))
        } else {
            (rhs(z0, h), rhs(z0, -h))
        };
        [(p[0] - m[0]) / (2.0 * h), (p[1] - m[1]) / (2.0 * h)]
    };
    let (c0, c1) = (dz(0), dz(1));
    eigenvalues_2x2(&Matrix::<2, 2>::new(c0[0], c1[0], c0[1], c1[1]))
}

fn assert_real_close(got: Complex<f64>, want: f64, rel: f64) {
    assert!(got.im.abs() < 1e-9, "eigenvalue {got} should be real");
    assert!(
        ((got.re - want) / want).abs() < rel,
        "eigenvalue {} vs {want}",
        got.re
    );
}

#[test]
fn car_a2_zero_dynamics_have_the_benchmark_eigenvalues() {
    let model = car("a2.toml");
    let ev = zero_dynamics_eigenvalues(&model, &Vector::<2>::zeros(), 1);
    assert_real_close(ev[0], 3.714, 5e-4);
    assert_real_close(ev[1], -1.300, 5e-4);
}

#[test]
fn car_a1_zero_dynamics_are_stable() {
    let model = car("a1.toml");
    let ev = zero_dynamics_eigenvalues(&model, &Vector::<2>::zeros(), 1);
    assert!(ev[0].re < 0.0 && ev[1].re < 0.0, "{ev:?}");
}

#[test]
fn fivebar_zero_dynamics_at_rest_are_the_benchmark_saddle() {
    let (model, q0) = fivebar();
    let ev = zero_dynamics_eigenvalues(&model, &q0, 4);
    println!("five-bar zero dynamics eigenvalues at q0: {ev:?}");
    assert_real_close(ev[0], 11.7, 5e-3);
    assert_real_close(ev[1], -7.4, 7e-3);
}

#[test]
fn servo_input_reproduces_the_requested_output_acceleration() {
    let (model, q0) = fivebar();
    let v = Vector::<5>::new(0.0, 0.0, 0.0, 0.0, 0.0);
    let d = AffineDynamics::evaluate(&model, &q0, &v, &Vector::<5>::zeros()).unwrap();
    let want = Vector::<2>::new(0.3, -0.2);
    let u = d.servo_input(&want).unwrap();
    let acc = d.acceleration(&u);
    let mut hj = Matrix::<2, 5>::zeros();
    let mut gj = Matrix::<2, 5>::zeros();
    model.output_jacobian(&q0, &mut hj);
    model.constraint_jacobian(&q0, &mut gj);
    assert!((hj * acc - want).norm() < 1e-12);
    assert!((gj * acc).norm() < 1e-12, "constraint acceleration");
}
