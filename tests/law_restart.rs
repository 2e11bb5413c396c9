//! A restarted plant needs no restarted controller: a restarted plant process starts again at
//! the horizon's start, and the law then behaves as a fresh one, because its filters (the rate
//! observer, the momentum observer and the adaptive bias of the non-minimum-phase law) restart
//! on a time that does not advance and the rest of every law is a function of the measurement
//! and the time. Checked in closed loop on B-mismatch with the best law of this build: after
//! 1.5 s of a first run, the used law and a fresh one give bitwise equal commands over a second
//! run from the start.

mod common;

use funnelrt_controller::ControlLaw;
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;

/// Runs `law` in closed loop with `plant` for `steps` periods; returns the commands.
fn closed_loop(
    plant: &mut impl Plant<5, 2>,
    law: &mut dyn ControlLaw<5, 2>,
    period: Nanos,
    steps: usize,
) -> Vec<Command<2>> {
    let mut meas = Measurement::default();
    let mut cmd = Command::default();
    (0..steps)
        .map(|_| {
            plant.measure(&mut meas);
            law.step(&meas, &mut cmd);
            plant.step(&cmd.u, period).expect("plant step");
            cmd
        })
        .collect()
}

#[test]
fn a_used_law_after_a_plant_restart_commands_what_a_fresh_law_does() {
    let scenario = Scenario::load(common::scenario("b-mismatch.toml")).expect("scenario");
    let System::FiveBar { model, plant, rest } = &scenario.system else {
        panic!("B-mismatch is a five-bar scenario");
    };
    let best = common::BestFiveBarLaw::of(&scenario);
    let new_law = || best.build(&scenario);
    let ff = best.table.as_ref().map(|t| t.initial_state::<5>());
    let (q, v) = fivebar_initial(model, plant, rest, &scenario.plant.initial, ff).unwrap();
    let new_plant = || {
        let start = PlantState {
            t: Nanos::from_secs_f64(scenario.horizon[0]),
            q,
            v,
        };
        SimulatedPlant::new(*plant, &PlantConfig::from_spec(&scenario.plant), start).unwrap()
    };
    let period = Nanos::from_secs_f64(scenario.control_period());
    let steps = |secs: f64| (secs / scenario.control_period()).round() as usize;

    let mut used = new_law();
    let first = closed_loop(&mut new_plant(), used.as_mut(), period, steps(1.5));
    let feedback_was_active = first.iter().any(|c| c.u_fb.norm() > 1e-6);
    assert!(
        feedback_was_active,
        "the first run exercised the law's state"
    );

    let after_restart = closed_loop(&mut new_plant(), used.as_mut(), period, steps(1.0));
    let fresh = closed_loop(&mut new_plant(), new_law().as_mut(), period, steps(1.0));
    let first_difference = after_restart
        .iter()
        .zip(&fresh)
        .position(|(a, b)| a.u != b.u || a.status != b.status);
    assert_eq!(
        first_difference, None,
        "law {}: the used law differs from a fresh one after the restart",
        best.choice
    );
}
