//! The projected RK4 integrator on benchmark B: its observed order, energy conservation,
//! constraint drift and agreement with a much finer step. Run with `--nocapture` to see the
//! measured figures (quoted in docs/integrator.md).

use std::path::PathBuf;

use funnelrt_plant::ProjectedRk4;
use funnelrt_plant::integrator::constraint_residuals;
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::scenario::{Scenario, System};

type V5 = Vector<5>;
type V2 = Vector<2>;

/// The default control period and substeps of the B scenarios (1 ms, 1 substep).
const H: f64 = 1e-3;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    Scenario::load(path).unwrap_or_else(|e| panic!("{e}"))
}

/// The nominal five-bar with the tool damper set to `d`, and its rest configuration.
fn fivebar(d: f64) -> (FiveBar, V5) {
    let System::FiveBar { model, rest, .. } = scenario("b-nominal").system else {
        panic!("five-bar")
    };
    let mut params = model.params;
    params.d = d;
    (FiveBar::new(params, model.delta0).unwrap(), rest)
}

/// A consistent moving state: the rest configuration with velocities of about 1 rad/s
/// (cranks turning against each other, tool swinging), projected onto G v = 0.
fn moving_state(model: &FiveBar, rest: &V5) -> (V5, V5) {
    let (mut q, mut v) = (*rest, V5::from([1.2, -0.8, 0.0, 0.0, 2.0]));
    ProjectedRk4::default()
        .project(model, &mut q, &mut v)
        .unwrap();
    assert!(v.norm() > 1.0, "the state moves: {v}");
    (q, v)
}

/// A smooth test input sampled and held per 1 ms period (zero-order hold), N·m.
fn held_input(k: usize) -> V2 {
    let t = k as f64 * H;
    V2::new(0.03 * (3.0 * t).sin(), -0.02 * (5.0 * t).cos())
}

/// Integrates `periods` control periods of 1 ms with `substeps` steps each, input `u(k)`,
/// calling `each(k + 1, q, v)` after every period.
fn integrate(
    model: &impl Model<5, 2, 2>,
    (mut q, mut v): (V5, V5),
    periods: usize,
    substeps: usize,
    u: impl Fn(usize) -> V2,
    mut each: impl FnMut(usize, &V5, &V5),
) -> (V5, V5) {
    let rk = ProjectedRk4::default();
    let h = H / substeps as f64;
    for k in 0..periods {
        let uk = u(k);
        for _ in 0..substeps {
            rk.step(model, &mut q, &mut v, &uk, &V5::zeros(), h)
                .unwrap();
        }
        each(k + 1, &q, &v);
    }
    (q, v)
}

#[test]
fn observed_convergence_order_is_four() {
    let (model, rest) = fivebar(0.005);
    let start = moving_state(&model, &rest);
    // 0.4 s with steps of 8, 4, 2 ms against 1/16 ms; u is held over each 8 ms so that every
    // step size sees the same piecewise-constant input.
    let run = |h: f64| -> (V5, V5) {
        let rk = ProjectedRk4::default();
        let (mut q, mut v) = start;
        let steps = (0.4 / h).round() as usize;
        for i in 0..steps {
            let hold = (i as f64 * h / 8e-3).floor() as usize;
            let u = held_input(hold * 8);
            rk.step(&model, &mut q, &mut v, &u, &V5::zeros(), h)
                .unwrap();
        }
        (q, v)
    };
    let reference = run(1e-3 / 16.0);
    // Error in positions and velocities alike (v in rad/s, weighted by 0.1 s).
    let errors: Vec<f64> = [8e-3, 4e-3, 2e-3]
        .iter()
        .map(|&h| {
            let (q, v) = run(h);
            (q - reference.0).norm() + 0.1 * (v - reference.1).norm()
        })
        .collect();
    let orders: Vec<f64> = errors.windows(2).map(|e| (e[0] / e[1]).log2()).collect();
    eprintln!(
        "convergence: errors at h = 8, 4, 2 ms: {:?}; observed orders {orders:.3?}",
        errors
            .iter()
            .map(|e| format!("{e:.3e}"))
            .collect::<Vec<_>>()
    );
    for p in orders {
        assert!((p - 4.0).abs() < 0.3, "observed order {p}");
    }
}

#[test]
fn energy_drifts_less_than_1e_8_relative_over_10_s_without_damping_or_input() {
    let (model, rest) = fivebar(0.0);
    let start = moving_state(&model, &rest);
    let e0 = model.energy(&start.0, &start.1);
    let mut worst = 0.0_f64;
    integrate(
        &model,
        start,
        10_000,
        1,
        |_| V2::zeros(),
        |_, q, v| {
            worst = worst.max((model.energy(q, v) - e0).abs() / e0);
        },
    );
    eprintln!("energy: E0 = {e0:.6e} J, max |E - E0|/E0 over 10 s at 1 ms = {worst:.3e}");
    assert!(worst < 1e-8, "relative energy drift {worst:e}");
    assert!(worst > 0.0, "the check sees the energy at all");
}

#[test]
fn constraint_residuals_stay_below_1e_10_over_10_s() {
    let (model, rest) = fivebar(0.005);
    let start = moving_state(&model, &rest);
    let (mut max_g, mut max_gv) = (0.0_f64, 0.0_f64);
    let (q, _) = integrate(&model, start, 10_000, 1, held_input, |_, q, v| {
        let (g, gv) = constraint_residuals(&model, q, v);
        max_g = max_g.max(g);
        max_gv = max_gv.max(gv);
    });
    eprintln!("residuals over 10 s at 1 ms: max |g| = {max_g:.3e} m, max |G v| = {max_gv:.3e} m/s");
    assert!(max_g < 1e-10 && max_gv < 1e-10, "{max_g:e} {max_gv:e}");
    assert!((q - start.0).norm() > 0.5, "the linkage moved: {q}");
}

#[test]
fn tip_agrees_with_a_32_times_finer_step_to_1e_6_m_over_every_half_second() {
    // The B-mismatch plant under a held input, 3 s; every 0.5 s window is restarted from the
    // default-step trajectory and integrated again with 32 substeps.
    let System::FiveBar { plant, .. } = scenario("b-mismatch").system else {
        panic!("five-bar")
    };
    let (_, rest) = fivebar(0.005);
    let start = moving_state(&plant, &rest);
    let mut window_starts = vec![start];
    integrate(&plant, start, 3000, 1, held_input, |k, q, v| {
        if k % 500 == 0 {
            window_starts.push((*q, *v));
        }
    });
    let mut worst = 0.0_f64;
    for (w, &s) in window_starts.iter().take(6).enumerate() {
        let offset = 500 * w;
        let mut coarse = Vec::with_capacity(500);
        integrate(
            &plant,
            s,
            500,
            1,
            |k| held_input(k + offset),
            |_, q, _| {
                coarse.push(plant.tip(q));
            },
        );
        integrate(
            &plant,
            s,
            500,
            32,
            |k| held_input(k + offset),
            |k, q, _| {
                worst = worst.max((plant.tip(q) - coarse[k - 1]).length());
            },
        );
    }
    eprintln!("agreement: max tip difference, 1 ms vs 1/32 ms, over 0.5 s windows = {worst:.3e} m");
    assert!(worst < 1e-6, "{worst:e} m");
    assert!(worst > 0.0);
}

#[test]
fn the_car_agrees_with_the_exact_zero_order_hold_solution_of_its_linear_ode() {
    // An independent reference for the unconstrained path (L = 0): the car is linear,
    // x' = A x + b u, so over a hold interval x(t + T) = e^{AT} x + ∫₀ᵀ e^{Aτ} dτ b u exactly,
    // both read off the exponential of the augmented matrix [[A, b], [0, 0]].
    use funnelrt_shared::model::Matrix;
    let System::Car { plant: car, .. } = scenario("a2-mismatch").system else {
        panic!("car")
    };
    let p = car.params;
    let mut mass = Matrix::<2, 2>::zeros();
    car.mass_matrix(&Vector::zeros(), &mut mass);
    let minv = mass.try_inverse().unwrap();
    let stiffness = Matrix::<2, 2>::new(0.0, 0.0, 0.0, p.k);
    let damping = Matrix::<2, 2>::new(0.0, 0.0, 0.0, p.d);
    let mut aug = Matrix::<5, 5>::zeros();
    aug.fixed_view_mut::<2, 2>(0, 2)
        .copy_from(&Matrix::<2, 2>::identity());
    aug.fixed_view_mut::<2, 2>(2, 0)
        .copy_from(&(-minv * stiffness));
    aug.fixed_view_mut::<2, 2>(2, 2)
        .copy_from(&(-minv * damping));
    aug.fixed_view_mut::<2, 1>(2, 4)
        .copy_from(&(minv * Vector::<2>::new(1.0, 0.0)));
    let phi = (aug * H).exp();
    let rk = ProjectedRk4::default();
    let (mut q, mut v) = (Vector::<2>::new(0.1, -0.05), Vector::<2>::new(0.3, 0.2));
    let mut exact = Vector::<5>::new(q[0], q[1], v[0], v[1], 0.0);
    let mut worst = 0.0_f64;
    for k in 0..10_000 {
        let u = Vector::<1>::new((k as f64 * H * 2.0).sin());
        exact[4] = u[0];
        exact = phi * exact;
        rk.step(&car, &mut q, &mut v, &u, &Vector::zeros(), H)
            .unwrap();
        worst = worst.max((q - exact.fixed_rows::<2>(0)).norm());
    }
    eprintln!("car: max |q - q_exact| over 10 s at 1 ms = {worst:.3e} m");
    assert!(worst < 1e-10, "{worst:e}");
    assert!(exact.fixed_rows::<2>(0).norm() > 0.1, "the car moved");
}

#[test]
fn tip_agrees_with_a_32_times_finer_step_under_inputs_that_jump_every_sample() {
    // Feedback-like input: white, 0.5 N·m per crank, a new value every 1 ms, for 0.5 s from the
    // B-mismatch plant's rest (projected onto its own constraints).
    use funnelrt_plant::noise::GaussianNoise;
    let System::FiveBar { plant, rest, .. } = scenario("b-mismatch").system else {
        panic!("five-bar")
    };
    let mut start = (rest, V5::zeros());
    ProjectedRk4::default()
        .project(&plant, &mut start.0, &mut start.1)
        .unwrap();
    let mut noise = GaussianNoise::new(5);
    let inputs: Vec<V2> = (0..500)
        .map(|_| V2::new(0.5 * noise.standard_normal(), 0.5 * noise.standard_normal()))
        .collect();
    let mut coarse = Vec::with_capacity(500);
    integrate(
        &plant,
        start,
        500,
        1,
        |k| inputs[k],
        |_, q, _| {
            coarse.push(plant.tip(q));
        },
    );
    let mut worst = 0.0_f64;
    let (_, v) = integrate(
        &plant,
        start,
        500,
        32,
        |k| inputs[k],
        |k, q, _| {
            worst = worst.max((plant.tip(q) - coarse[k - 1]).length());
        },
    );
    eprintln!("agreement under jumping inputs: max tip difference = {worst:.3e} m");
    assert!(worst < 1e-6, "{worst:e} m");
    assert!(v.norm() > 0.1, "the input moved the linkage: {v}");
}
