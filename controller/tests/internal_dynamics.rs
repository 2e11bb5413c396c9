//! The internal-dynamics formulas of `docs/method.md` §3 (coordinates of the internal dynamics)
//! against a simulated DAE trajectory: the
//! plant's projected RK4 integrates the full model under a time-varying input; along the
//! trajectory η = (ψ(q), N M v) is differentiated by central differences and compared with the
//! formulas η1' = C v, η2' = N Ṁ v + N f, which contain neither u nor the multipliers. The
//! recovery (y, y', η) → (q, v) must return the simulated state.

use std::path::PathBuf;

use funnelrt_controller::internal::{InternalCoordinates, ZeroDynamics};
use funnelrt_plant::ProjectedRk4;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::scenario::{Scenario, System};

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

/// Simulates `model` from (q0, v0) under `input(t)` with step h; returns (q, v) per step.
fn trajectory<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    q0: Vector<N>,
    v0: Vector<N>,
    input: impl Fn(f64) -> Vector<M>,
    h: f64,
    steps: usize,
) -> Vec<(Vector<N>, Vector<N>)> {
    let rk = ProjectedRk4::default();
    let (mut q, mut v) = (q0, v0);
    let mut out = vec![(q, v)];
    for k in 0..steps {
        // The input changes within the run, never within a step (the plant's hold).
        let u = input(k as f64 * h);
        rk.step(model, &mut q, &mut v, &u, &Vector::<N>::zeros(), h)
            .unwrap();
        out.push((q, v));
    }
    out
}

/// Max relative error of the formulas against central differences of η along the trajectory,
/// and the size of the Ṁ term (which a wrong formula would drop).
fn check_rates<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    coords: &InternalCoordinates<N, 1>,
    traj: &[(Vector<N>, Vector<N>)],
    h: f64,
) -> (f64, f64) {
    let eta: Vec<(Vector<1>, Vector<1>)> =
        traj.iter().map(|(q, v)| coords.eta(model, q, v)).collect();
    let mut worst = 0.0_f64;
    let mut mass_term = 0.0_f64;
    for k in 1..traj.len() - 1 {
        let (q, v) = &traj[k];
        let (d1, d2) = coords.eta_rates(model, q, v);
        let fd1 = (eta[k + 1].0 - eta[k - 1].0) / (2.0 * h);
        let fd2 = (eta[k + 1].1 - eta[k - 1].1) / (2.0 * h);
        let scale = 1.0 + d1.norm() + d2.norm();
        worst = worst
            .max((d1 - fd1).norm() / scale)
            .max((d2 - fd2).norm() / scale);
        let mut mass_rate = Vector::<N>::zeros();
        model.mass_rate_times_v(q, v, &mut mass_rate);
        mass_term = mass_term.max((coords.momentum * mass_rate).norm());
    }
    (worst, mass_term)
}

/// (q, v) recovered from (y, y', η) with a perturbed Newton start equals the simulated state.
fn check_recovery<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    coords: &InternalCoordinates<N, 1>,
    traj: &[(Vector<N>, Vector<N>)],
) -> f64 {
    let mut worst = 0.0_f64;
    for (q, v) in traj.iter().step_by(50) {
        let mut y = Vector::<M>::zeros();
        let mut hj = Matrix::<M, N>::zeros();
        model.output(q, &mut y);
        model.output_jacobian(q, &mut hj);
        let (e1, e2) = coords.eta(model, q, v);
        let guess = q + Vector::<N>::repeat(1e-3);
        let (qr, vr) = coords
            .recover(model, &y, &(hj * v), (&e1, &e2), &guess)
            .unwrap();
        worst = worst
            .max((qr - q).amax())
            .max((vr - v).amax() / (1.0 + v.amax()));
    }
    worst
}

#[test]
fn fivebar_internal_rates_match_finite_differences_along_a_forced_dae_trajectory() {
    let System::FiveBar { model, rest, .. } = scenario("b-nominal.toml").system else {
        unreachable!()
    };
    let coords = InternalCoordinates::fivebar(&model);
    let h = 1e-4;
    let input = |t: f64| Vector::<2>::new(0.05 * (7.0 * t).sin(), -0.04 * (5.0 * t).cos());
    let traj = trajectory(&model, rest, Vector::<5>::zeros(), input, h, 3000);
    let (err, mass_term) = check_rates(&model, &coords, &traj, h);
    println!("five-bar: max relative rate error {err:e}, |N Mdot v| up to {mass_term:e}");
    assert!(err < 1e-7, "rate formula vs finite differences: {err:e}");
    assert!(
        mass_term > 1e3 * err,
        "the Ṁ term matters on this trajectory: {mass_term:e}"
    );
    let rec = check_recovery(&model, &coords, &traj);
    assert!(rec < 1e-11, "recovery error {rec:e}");
}

#[test]
fn car_internal_rates_match_finite_differences_along_a_forced_trajectory() {
    let System::Car { model, .. } = scenario("a2.toml").system else {
        unreachable!()
    };
    let coords = InternalCoordinates::car(&model);
    let h = 1e-3;
    let input = |t: f64| Vector::<1>::new(2.0 * (1.3 * t).sin() + 0.5);
    let traj = trajectory(
        &model,
        Vector::<2>::new(0.1, -0.2),
        Vector::<2>::new(0.0, 0.3),
        input,
        h,
        3000,
    );
    let (err, _) = check_rates(&model, &coords, &traj, h);
    println!("car: max relative rate error {err:e}");
    assert!(err < 1e-6, "{err:e}");
    let rec = check_recovery(&model, &coords, &traj);
    assert!(rec < 1e-12, "recovery error {rec:e}");
}

#[test]
fn the_servo_rate_of_the_solver_chart_agrees_with_the_simulated_plant() {
    // Drive the plant with the servo input of a state; its η1'' must be the chart's z'.
    let System::FiveBar { model, rest, .. } = scenario("b-nominal.toml").system else {
        unreachable!()
    };
    let coords = InternalCoordinates::fivebar(&model);
    let zd = ZeroDynamics::new(&model, coords);
    let mut y0 = Vector::<2>::zeros();
    model.output(&rest, &mut y0);
    let yref = [
        y0 + Vector::<2>::new(0.01, -0.005),
        Vector::<2>::new(0.05, 0.02),
        Vector::<2>::new(-0.3, 0.4),
    ];
    let z = Vector::<2>::new(0.02, -0.1);
    let (dz, s) = zd.rate(&yref, &z, &rest).unwrap();
    // Integrate with u = s.u held a short step forward and back: central difference of η1'.
    let h = 1e-5;
    let rk = ProjectedRk4::default();
    let (mut qp, mut vp) = (s.q, s.v);
    rk.step(&model, &mut qp, &mut vp, &s.u, &Vector::<5>::zeros(), h)
        .unwrap();
    let (mut qm, mut vm) = (s.q, s.v);
    rk.step(&model, &mut qm, &mut vm, &s.u, &Vector::<5>::zeros(), -h)
        .unwrap();
    let rate = |v: &Vector<5>| (coords.position * v)[0];
    let fd = (rate(&vp) - rate(&vm)) / (2.0 * h);
    assert!(
        (fd - dz[1]).abs() < 1e-7 * (1.0 + dz[1].abs()),
        "{fd} vs {}",
        dz[1]
    );
    // And the output acceleration is the requested y_ref''.
    let mut hj_p = Matrix::<2, 5>::zeros();
    model.output_jacobian(&qp, &mut hj_p);
    let mut hj_m = Matrix::<2, 5>::zeros();
    model.output_jacobian(&qm, &mut hj_m);
    let ydd = (hj_p * vp - hj_m * vm) / (2.0 * h);
    assert!((ydd - yref[2]).norm() < 1e-6, "{ydd} vs {}", yref[2]);
}
