//! The simulated plant behind the `Plant` interface: seeded noise, switched disturbances,
//! initial states in the plant's geometry, and statuses instead of panics.

use std::path::PathBuf;

use funnelrt_plant::initial::{InitialStateError, fivebar_initial};
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant, StepError};
use funnelrt_shared::model::Vector;
use funnelrt_shared::model::fivebar::FiveBar;
use funnelrt_shared::scenario::{Disturbance, InitialState, NoiseSpec, Scenario, System};
use funnelrt_shared::signals::Measurement;
use funnelrt_shared::time::Nanos;

const T: Nanos = Nanos(1_000_000);

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("../scenarios/{name}.toml"));
    Scenario::load(path).unwrap_or_else(|e| panic!("{e}"))
}

fn mismatch() -> (FiveBar, FiveBar, Vector<5>, Scenario) {
    let s = scenario("b-mismatch");
    let System::FiveBar { model, plant, rest } = s.system.clone() else {
        panic!("five-bar")
    };
    (model, plant, rest, s)
}

fn at_rest(q: Vector<5>) -> PlantState<5> {
    PlantState {
        t: Nanos::ZERO,
        q,
        v: Vector::zeros(),
    }
}

fn noisy_plant(seed: u64) -> SimulatedPlant<FiveBar, 5, 2, 2> {
    let (model, plant, rest, s) = mismatch();
    let (q, _) = fivebar_initial(&model, &plant, &rest, &s.plant.initial, None).unwrap();
    let mut config = PlantConfig::from_spec(&s.plant);
    config.noise.seed = seed;
    SimulatedPlant::new(plant, &config, at_rest(q)).unwrap()
}

fn measurements(plant: &mut impl Plant<5, 2>, n: usize) -> Vec<Measurement<5, 2>> {
    let mut out = Vec::with_capacity(n);
    let mut m = Measurement::default();
    for _ in 0..n {
        plant.measure(&mut m);
        out.push(m);
        plant.step(&Vector::zeros(), T).unwrap();
    }
    out
}

#[test]
fn noise_is_reproducible_with_equal_seeds_and_differs_with_different_seeds() {
    let a = measurements(&mut noisy_plant(1), 200);
    let b = measurements(&mut noisy_plant(1), 200);
    let c = measurements(&mut noisy_plant(2), 200);
    assert_eq!(a, b, "equal seeds give bitwise equal measurements");
    assert!(
        a.iter().zip(&c).all(|(x, y)| x.q != y.q && x.y != y.y),
        "different seeds give different noise at every sample"
    );
    // The noise has the scenario's standard deviations (1e-5) around the true values; the
    // velocity is measured exactly.
    let mut plant = noisy_plant(3);
    let (mut sq, mut sy, n) = (0.0, 0.0, 2000);
    let mut m = Measurement::default();
    for _ in 0..n {
        plant.measure(&mut m);
        let truth = plant.truth();
        sq += (m.q - plant.state().q).norm_squared() / 5.0;
        sy += (m.y - truth.y).norm_squared() / 2.0;
        assert_eq!(m.v, plant.state().v);
    }
    let (std_q, std_y) = ((sq / n as f64).sqrt(), (sy / n as f64).sqrt());
    assert!((std_q / 1e-5 - 1.0).abs() < 0.05, "q noise std {std_q:e}");
    assert!((std_y / 1e-5 - 1.0).abs() < 0.05, "y noise std {std_y:e}");
}

#[test]
fn a_channel_with_zero_standard_deviation_is_measured_exactly() {
    let mut plant = noisy_plant(4);
    let mut config = PlantConfig::from_spec(&mismatch().3.plant);
    config.noise.q_std = 0.0;
    let state = *plant.state();
    let mut only_y = SimulatedPlant::new(*plant.model(), &config, state).unwrap();
    let mut m = Measurement::default();
    let (mut sy, n) = (0.0, 2000);
    for _ in 0..n {
        only_y.measure(&mut m);
        assert_eq!(m.q, only_y.state().q, "q_std = 0: q exact");
        sy += (m.y - only_y.truth().y).norm_squared() / 2.0;
    }
    let std_y = (sy / n as f64).sqrt();
    assert!((std_y / 1e-5 - 1.0).abs() < 0.05, "y noise std {std_y:e}");
    plant.measure(&mut m);
    assert_ne!(m.q, plant.state().q, "q_std > 0: q noisy");
}

#[test]
fn a_disturbance_enters_only_after_its_start_time() {
    // At rest with the tool at its spring rest angle the five-bar is in equilibrium: without
    // input it stays put exactly until the torque on crank 1 switches on at t = 0.3 s.
    let (model, _, rest, _) = mismatch();
    let config = PlantConfig {
        disturbances: vec![Disturbance {
            coordinate: 0,
            value: 0.02,
            t_start: 0.3,
        }],
        ..PlantConfig::ideal(1)
    };
    let mut plant = SimulatedPlant::new(model, &config, at_rest(rest)).unwrap();
    let q0 = plant.state().q;
    for k in 0..600 {
        let before = *plant.state();
        plant.step(&Vector::zeros(), T).unwrap();
        let moved = (plant.state().q - q0).norm() + plant.state().v.norm();
        if k < 300 {
            assert!(
                moved < 1e-12,
                "moved by {moved:e} at t = {:?} before t_start",
                before.t
            );
        } else {
            assert!(
                moved > 0.0,
                "still at rest at t = {:?} after t_start",
                before.t
            );
        }
    }
    // The torque accelerates crank 1 positively.
    assert!(plant.state().v[0] > 0.0);
}

#[test]
fn a_tip_offset_start_is_assembled_at_rest_in_the_perturbed_geometry() {
    let (model, plant, rest, s) = mismatch();
    let (q, v) = fivebar_initial(&model, &plant, &rest, &s.plant.initial, None).unwrap();
    assert_eq!(v, Vector::<5>::zeros());
    let tip = plant.tip(&q);
    let want = model.tip(&rest) + glam::DVec2::new(0.001, 0.0);
    assert!((tip - want).length() < 1e-12, "{tip} vs {want}");
    let sim = SimulatedPlant::new(plant, &PlantConfig::ideal(1), at_rest(q)).unwrap();
    assert!(sim.truth().g_norm < 1e-14, "closes the loop of the plant");
    // Not of the nominal model: l2 differs by 1 %.
    let nominal = SimulatedPlant::new(model, &PlantConfig::ideal(1), at_rest(rest)).unwrap();
    assert!((nominal.truth().y - sim.truth().y).norm() > 5e-4);
    let err = fivebar_initial(&model, &plant, &rest, &InitialState::Feedforward, None);
    assert_eq!(err, Err(InitialStateError::FeedforwardMissing));
}

#[test]
fn non_finite_inputs_and_states_are_statuses_and_leave_the_state_unchanged() {
    let (model, _, rest, _) = mismatch();
    let mut plant = SimulatedPlant::new(model, &PlantConfig::ideal(2), at_rest(rest)).unwrap();
    let before = *plant.state();
    assert_eq!(
        plant.step(&Vector::<2>::new(f64::NAN, 0.0), T),
        Err(StepError::NonFiniteInput)
    );
    assert_eq!(
        plant.step(&Vector::<2>::new(0.0, f64::INFINITY), T),
        Err(StepError::NonFiniteInput)
    );
    assert_eq!(*plant.state(), before);
    let mut bad = before;
    bad.v[2] = f64::NAN;
    assert_eq!(plant.set_state(bad), Err(StepError::NonFiniteState));
    assert_eq!(*plant.state(), before);
    // A huge but finite input blows the state up within a step: a status, not a panic.
    let blown = plant.step(&Vector::<2>::new(1e200, -1e200), T);
    assert!(blown.is_err(), "{blown:?}");
    assert_eq!(*plant.state(), before);
}

#[test]
fn set_state_projects_an_inconsistent_state_onto_the_constraints() {
    let (model, _, rest, _) = mismatch();
    let mut plant = SimulatedPlant::new(model, &PlantConfig::ideal(1), at_rest(rest)).unwrap();
    let mut off = at_rest(rest);
    off.q[2] += 1e-3;
    off.v = Vector::from([1.0, 0.0, 0.0, 0.0, 0.0]);
    plant.set_state(off).unwrap();
    let truth = plant.truth();
    assert!(truth.g_norm < 1e-13 && truth.gv_norm < 1e-13, "{truth:?}");
    assert!((plant.state().q - off.q).norm() < 2e-3);
}

#[test]
fn the_time_advances_by_exactly_the_hold_interval() {
    let (model, _, rest, _) = mismatch();
    let mut plant = SimulatedPlant::new(
        model,
        &PlantConfig {
            noise: NoiseSpec::default(),
            ..PlantConfig::ideal(3)
        },
        at_rest(rest),
    )
    .unwrap();
    for _ in 0..1000 {
        plant.step(&Vector::zeros(), T).unwrap();
    }
    assert_eq!(plant.state().t, Nanos(1_000_000_000));
}

/// A moving five-bar plant (cranks driven) with `config`, from rest.
fn driven(config: &PlantConfig) -> SimulatedPlant<FiveBar, 5, 2, 2> {
    let (model, _, rest, _) = mismatch();
    SimulatedPlant::new(model, config, at_rest(rest)).unwrap()
}

#[test]
fn a_delay_of_d_samples_reports_the_state_of_d_samples_earlier_stamped_now() {
    let u = Vector::<2>::new(0.05, -0.03);
    let mut exact = driven(&PlantConfig::ideal(1));
    let delayed_config = PlantConfig {
        delay_samples: 3,
        ..PlantConfig::ideal(1)
    };
    let mut delayed = driven(&delayed_config);
    let (mut m_exact, mut m_delayed) = (Measurement::default(), Measurement::default());
    let mut history = Vec::new();
    for k in 0..50 {
        exact.measure(&mut m_exact);
        delayed.measure(&mut m_delayed);
        history.push(m_exact);
        let want = history[k.max(3) - 3];
        assert_eq!(
            m_delayed.t, m_exact.t,
            "sample {k}: stamped with the current time"
        );
        assert_eq!(
            (m_delayed.q, m_delayed.v, m_delayed.y),
            (want.q, want.v, want.y),
            "sample {k}"
        );
        exact.step(&u, T).unwrap();
        delayed.step(&u, T).unwrap();
    }
    assert_ne!(m_delayed.q, m_exact.q, "the state moved");
}

#[test]
fn an_actuator_limit_clamps_every_input_in_the_plant() {
    let limited_config = PlantConfig {
        input_limit: Some(0.02),
        ..PlantConfig::ideal(1)
    };
    let mut limited = driven(&limited_config);
    let mut clamped = driven(&PlantConfig::ideal(1));
    for _ in 0..100 {
        limited.step(&Vector::<2>::new(0.5, -0.01), T).unwrap();
        clamped.step(&Vector::<2>::new(0.02, -0.01), T).unwrap();
    }
    assert_eq!(limited.state(), clamped.state());
    assert!(limited.state().v.norm() > 0.0, "it moved");
    assert!(matches!(
        limited.step(&Vector::<2>::new(f64::NAN, 0.0), T),
        Err(StepError::NonFiniteInput)
    ));
}

#[test]
fn velocity_noise_has_its_standard_deviation_and_is_drawn_after_q_and_y() {
    let config = |v_std: f64| PlantConfig {
        noise: NoiseSpec {
            seed: 7,
            q_std: 1e-5,
            y_std: 1e-5,
            v_std,
        },
        ..PlantConfig::ideal(1)
    };
    let (model, _, rest, _) = mismatch();
    let mut noisy = SimulatedPlant::new(model, &config(1e-4), at_rest(rest)).unwrap();
    let mut exact_v = SimulatedPlant::new(model, &config(0.0), at_rest(rest)).unwrap();
    let n = 4000;
    let (mut m, mut m0) = (Measurement::default(), Measurement::default());
    let mut sum_sq = 0.0;
    for k in 0..n {
        noisy.measure(&mut m);
        exact_v.measure(&mut m0);
        if k == 0 {
            // The v draws follow the q and y draws: v_std = 0 keeps earlier seeds' streams.
            assert_eq!((m.q, m.y), (m0.q, m0.y), "q and y of the first sample");
        }
        assert_eq!(m0.v, exact_v.state().v);
        sum_sq += (m.v - noisy.state().v).norm_squared() / 5.0;
    }
    let std_v = (sum_sq / n as f64).sqrt();
    assert!((std_v / 1e-4 - 1.0).abs() < 0.05, "v noise std {std_v:e}");
}
