//! The new output's first derivative is free of the input at every state, not only on the
//! reference (`docs/funnel-feedback.md` §3, the momentum chart): at states of a B-mismatch
//! closed-loop run (ff+fb, read back from its run.csv, off the nominal reference by the
//! mismatch floor), the time derivative of χ along the nominal DAE, v' = a0 + W u, does not
//! change with u to round-off, while the velocity-chart output of the earlier law
//! (ν = δz' − hᵀδy', h frozen on the reference) has a u-coefficient of the order of the
//! distance from the reference. At the same states the law's own χ' (computed from the state
//! by the model, no acceleration) equals that derivative up to the schedule's interpolation.

use std::path::PathBuf;

use funnelrt::simulate::simulate_scenario;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_controller::funnel::non_minimum_phase::residual_acceleration;
use funnelrt_controller::funnel::schedule::NewOutputSchedule;
use funnelrt_controller::internal::{InternalCoordinates, ZeroDynamics};
use funnelrt_shared::model::dynamics::AffineDynamics;
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::model::{Matrix, Model, Vector};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::signals::ControlStatus;
use funnelrt_shared::table::TableSample;

/// One recorded closed-loop state: t, q, v.
type State = (f64, Vector<5>, Vector<5>);

/// The B-mismatch ff+fb trajectory, every `stride`-th row of its run.csv from t = 0.5 s,
/// simulated into a directory of the calling test's own (`test`): the tests of this file run in
/// parallel, and one clearing the directory while the other writes its run.csv would break it.
fn closed_loop_states(scenario: &Scenario, stride: usize, test: &str) -> Vec<State> {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("momentum-chart-{test}"));
    let _ = std::fs::remove_dir_all(&dir);
    let summary = simulate_scenario(scenario, ControllerChoice::FfFb, &dir).unwrap();
    assert!(summary.completed, "{:?}", summary.error);
    let text = std::fs::read_to_string(dir.join("run.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (qc, vc, tc) = (col("q1"), col("v1"), col("t"));
    lines
        .map(|l| {
            l.split(',')
                .map(|x| x.parse().unwrap())
                .collect::<Vec<f64>>()
        })
        .filter(|r| r[tc] >= 0.5)
        .step_by(stride)
        .map(|r| {
            (
                r[tc],
                Vector::<5>::from_fn(|i, _| r[qc + i]),
                Vector::<5>::from_fn(|i, _| r[vc + i]),
            )
        })
        .collect()
}

#[test]
fn the_rate_of_the_new_output_is_free_of_the_input_at_closed_loop_states_off_the_reference() {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml");
    let scenario = Scenario::load(path).unwrap();
    let System::FiveBar { model, .. } = &scenario.system else {
        panic!("five-bar")
    };
    let model: FiveBar = *model;
    let table = generate(&scenario, &GeneratorOptions::default(), &mut |_| {})
        .unwrap()
        .table;
    let coords = InternalCoordinates::fivebar(&model);
    let rows: Vec<TableSample<5, 2, 2>> = (0..table.len()).map(|i| table.sample(i)).collect();
    let schedule = NewOutputSchedule::build(
        &ZeroDynamics::new(&model, coords),
        &rows,
        table.sample_period(),
    )
    .unwrap();
    let states = closed_loop_states(&scenario, 100, "rate");
    assert!(states.len() >= 20, "{} states", states.len());

    // χ as a function of (t, q, v), with the tip output of the nominal kinematics.
    let chi_at = |t: f64, q: &Vector<5>, v: &Vector<5>| {
        let mut st = ControlStatus::OK;
        let s = schedule.at(t, &mut st);
        let mut y = Vector::<2>::zeros();
        model.output(q, &mut y);
        s.new_output(&s.deviation(&model, &coords, q, v, &y))[0]
    };
    let eps = 1e-6;
    let (mut worst_ratio, mut worst_law, mut largest_old) = (0.0f64, 0.0f64, 0.0f64);
    let (mut parasitic, mut observer_weight) = (0.0f64, 0.0f64);
    // χ' of the law as a function of (t, q, v).
    let rate_at = |t: f64, q: &Vector<5>, v: &Vector<5>| {
        let mut st = ControlStatus::OK;
        let s = schedule.at(t, &mut st);
        let mut y = Vector::<2>::zeros();
        model.output(q, &mut y);
        s.new_output(&s.deviation(&model, &coords, q, v, &y))[1]
    };
    for (t, q, v) in &states {
        let dynamics = AffineDynamics::evaluate(&model, q, v, &Vector::<5>::zeros()).unwrap();
        // dχ/dt along the nominal DAE with input u, by a central difference in time.
        let rate = |u: &Vector<2>| {
            let a = dynamics.acceleration(u);
            (chi_at(t + eps, &(q + v * eps), &(v + a * eps))
                - chi_at(t - eps, &(q - v * eps), &(v - a * eps)))
                / (2.0 * eps)
        };
        let mut mass = Matrix::<5, 5>::zeros();
        model.mass_matrix(q, &mut mass);
        let momentum_row = coords.momentum * mass;
        let mut st = ControlStatus::OK;
        let s = schedule.at(*t, &mut st);
        for j in 0..2 {
            let du = Vector::<2>::from_fn(|i, _| if i == j { 1.0 } else { 0.0 });
            // Affine in u: the central difference in u is exact up to round-off.
            let d_chi = (rate(&du) - rate(&-du)) / 2.0;
            // The terms that cancel: |n| Σ_i |(N M)_i W_ij|.
            let scale: f64 = s.n[0].abs()
                * (0..5)
                    .map(|i| (momentum_row[i] * dynamics.w[(i, j)]).abs())
                    .sum::<f64>();
            worst_ratio = worst_ratio.max(d_chi.abs() / scale);
        }
        // χ'' = d/dt χ' along v' = a0 + W u: its u-coefficient g_u (O(δ), zero on the
        // reference) weights the observer's error in the law's level 2 (by g_u S⁻¹), and
        // |g_u| / |pᵀ S| is the time constant of this relative-degree-2 path against χ'''.
        let second = |u: &Vector<2>| {
            let a = dynamics.acceleration(u);
            (rate_at(t + eps, &(q + v * eps), &(v + a * eps))
                - rate_at(t - eps, &(q - v * eps), &(v - a * eps)))
                / (2.0 * eps)
        };
        let g_u = Vector::<2>::from_fn(|j, _| {
            let du = Vector::<2>::from_fn(|i, _| if i == j { 1.0 } else { 0.0 });
            (second(&du) - second(&-du)) / 2.0
        });
        let main = (s.p.transpose() * dynamics.gain).norm();
        parasitic = parasitic.max(g_u.norm() / main);
        let s_inv = dynamics.gain.try_inverse().unwrap();
        observer_weight = observer_weight.max((g_u.transpose() * s_inv).norm());
        // The law's χ' from the state alone against the derivative (any u; the recorded one).
        let mut y = Vector::<2>::zeros();
        model.output(q, &mut y);
        let law = s.new_output(&s.deviation(&model, &coords, q, v, &y))[1];
        let dae = rate(&Vector::<2>::zeros());
        worst_law = worst_law.max((law - dae).abs() / dae.abs().max(1.0));
        // The earlier velocity-chart output ν = C v − hᵀ h'(q) v, h = C W S⁻¹ frozen on the
        // reference: its u-coefficient (C − hᵀ h'(q)) W(q) at this state, relative to C W.
        let reference = rows
            .iter()
            .min_by(|a, b| (a.t - t).abs().total_cmp(&(b.t - t).abs()))
            .unwrap();
        let at_ref =
            AffineDynamics::evaluate(&model, &reference.q, &reference.v, &Vector::<5>::zeros())
                .unwrap();
        let s_inv = at_ref.gain.try_inverse().unwrap();
        let h = coords.position * at_ref.w * s_inv;
        let mut h_jac = Matrix::<2, 5>::zeros();
        model.output_jacobian(q, &mut h_jac);
        let old = (coords.position - h * h_jac) * dynamics.w;
        let size = (coords.position * dynamics.w).norm();
        largest_old = largest_old.max(old.norm() / size);
    }
    eprintln!(
        "{} states: |∂χ'/∂u| / cancelled terms ≤ {worst_ratio:.2e}; law's χ' vs dχ/dt ≤ \
         {worst_law:.2e} (relative); velocity-chart u-coefficient up to {largest_old:.2e} of C W; \
         |∂χ''/∂u| / |pᵀS| ≤ {parasitic:.2e} s; observer weight |∂χ''/∂u S⁻¹| ≤ \
         {observer_weight:.2e} (χ'' per m/s²)",
        states.len()
    );
    // The relative-degree-2 path of χ'' (the nonlinearity off the reference) is at least ten
    // times faster than the chain's time scale 1/ω (83 ms on B).
    let omega = scenario.control.time_scale;
    assert!(
        parasitic < 0.1 / omega,
        "|∂χ''/∂u| / |pᵀS| = {parasitic:.3e} s against 1/ω = {:.3e} s",
        1.0 / omega
    );
    assert!(worst_ratio < 1e-10, "χ' depends on u: {worst_ratio:.3e}");
    // The law reads the stored rates m', n', k' of the schedule; d/dt of the interpolated
    // schedule is the slope between rows 0.5 ms apart: they differ by O(period · m''), the
    // 2e-5 measured here.
    assert!(worst_law < 1e-4, "law's χ' off by {worst_law:.3e}");
    // The check can fail: the velocity chart's u-path is visible at the same states.
    assert!(
        largest_old > 1e-4,
        "velocity chart u-coefficient {largest_old:.3e}"
    );
}

#[test]
fn the_residual_acceleration_carries_the_momentum_residual_and_leaves_constraints_and_output_alone()
{
    // Level 2 with `residual_acceleration` differentiates along a + Δa(r̂): Δa must change the
    // unactuated momentum's rate by r and neither the constraint nor the output acceleration
    // (which the rate observer already sees), at states off the reference.
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml");
    let scenario = Scenario::load(path).unwrap();
    assert!(
        scenario.control.residual_acceleration,
        "B-mismatch has it on"
    );
    let System::FiveBar { model, .. } = &scenario.system else {
        panic!("five-bar")
    };
    let model: FiveBar = *model;
    let coords = InternalCoordinates::fivebar(&model);
    let states = closed_loop_states(&scenario, 100, "residual");
    let r = 3.0; // the size of n r̂ / n on B-mismatch in the deceleration
    let mut worst = 0.0f64;
    for (_, q, _) in &states {
        let da = residual_acceleration(&model, &coords, q, r).unwrap();
        let (mut g, mut h, mut mass) = (
            Matrix::<2, 5>::zeros(),
            Matrix::<2, 5>::zeros(),
            Matrix::<5, 5>::zeros(),
        );
        model.constraint_jacobian(q, &mut g);
        model.output_jacobian(q, &mut h);
        model.mass_matrix(q, &mut mass);
        let scale = da.norm() * (g.norm() + h.norm());
        worst = worst
            .max((g * da).norm() / scale)
            .max((h * da).norm() / scale)
            .max(((coords.momentum * mass * da)[0] - r).abs() / r);
    }
    assert!(worst < 1e-12, "residual acceleration off by {worst:.3e}");
}
