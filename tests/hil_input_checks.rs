//! The plant side of the checks: inputs that are non-finite, beyond the actuator bound, of the
//! wrong schema or dimension, or going backwards within a controller session are rejected,
//! counted and never applied; the plant holds the last valid input until its timeout, then
//! applies the safe input. In-process plant loop on real iceoryx2 ports, clock as data.

mod common;

use funnelrt_plant::process::{self as plant_process, PlantLoop, PlantLoopModel};
use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::model::Vector;
use funnelrt_shared::model::car::Car;
use funnelrt_shared::msg::{ControlInput, PlantStatus, Reject};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::services::{self, Sender};
use funnelrt_shared::signals::Command;
use funnelrt_shared::time::Nanos;

#[test]
fn bad_inputs_are_rejected_counted_and_never_applied_and_silence_leads_to_the_safe_input() {
    let scenario = Scenario::load(common::scenario("a1.toml")).unwrap();
    let System::Car { plant, .. } = &scenario.system else {
        panic!("A1 is a car scenario")
    };
    let period = Nanos(1_000_000);
    let prefix = common::unique_prefix("input_checks");
    let mut sim = SimulatedPlant::<Car, 2, 0, 1>::new(
        *plant,
        &PlantConfig::from_spec(&scenario.plant),
        PlantState {
            t: Nanos::ZERO,
            q: Vector::zeros(),
            v: Vector::zeros(),
        },
    )
    .unwrap();
    let (_node, ports) = plant_process::open_ports("input_checks_plant", &prefix).unwrap();
    let safe = Vector::<1>::new(-0.5);
    let mut lp = PlantLoop::new(
        PlantLoopModel {
            period,
            input_timeout: period.times(3),
            safe_input: safe,
            input_bound: 10.0,
        },
        &mut sim,
        ports,
        7,
        100,
    );
    let controller_node = services::create_node("input_checks_controller").unwrap();
    let tx = Sender::<ControlInput>::open(&controller_node, &prefix).unwrap();
    let input = |seq: u64, u: f64| {
        let mut msg = ControlInput::from_command(&Command::<1> {
            u: Vector::<1>::new(u),
            ..Command::default()
        });
        msg.session = 5;
        msg.seq = seq;
        msg.state_seq = seq;
        msg
    };
    let at = |k: i64| Nanos(1_000_000_000) + period.times(k);

    // Per period k: the message sent before the plant reads (or none), the input it must
    // apply, its status (1 SAFE_INPUT, 2 INPUT_REJECTED, 4 LATE_INPUT: the held input answers
    // an older state) and the rejection counted. Timeout 3 periods: the valid input of period 1
    // is still held in period 4 and too old in period 5.
    let mut wrong_schema = input(4, 2.0);
    wrong_schema.schema_version = 7;
    let mut wrong_dimension = input(5, 2.0);
    wrong_dimension.m = 2;
    let cases: Vec<(Option<ControlInput>, f64, PlantStatus, Option<Reject>)> = vec![
        (Some(input(0, 1.0)), 1.0, PlantStatus::OK, None),
        (Some(input(1, 1.5)), 1.5, PlantStatus::OK, None),
        (
            Some(input(2, f64::NAN)),
            1.5,
            PlantStatus(2 | 4),
            Some(Reject::NonFinite),
        ),
        (
            Some(input(3, 50.0)),
            1.5,
            PlantStatus(2 | 4),
            Some(Reject::OutOfRange),
        ),
        (
            Some(wrong_schema),
            1.5,
            PlantStatus(2 | 4),
            Some(Reject::SchemaVersion),
        ),
        (
            Some(wrong_dimension),
            -0.5,
            PlantStatus(2 | 1),
            Some(Reject::Dimension),
        ),
        (Some(input(6, 2.5)), 2.5, PlantStatus::OK, None),
        (
            Some(input(1, 9.0)),
            2.5,
            PlantStatus(2 | 4),
            Some(Reject::SeqBackwards),
        ),
        (None, 2.5, PlantStatus(4), None),
        (None, 2.5, PlantStatus(4), None),
        (None, -0.5, PlantStatus(1), None),
        (None, -0.5, PlantStatus(1), None),
    ];
    for (k, (msg, u, status, reject)) in cases.iter().enumerate() {
        let k = k as i64;
        let published = lp.publish_state(k as u64, || at(k));
        if let Some(msg) = msg {
            tx.send(msg).unwrap();
        }
        let got = lp
            .apply_and_step(published, at(k) + Nanos(500_000), true)
            .unwrap();
        let row = lp.log().rows().last().copied().unwrap();
        assert_eq!(row.command.u[0], *u, "input applied in period {k}");
        assert_eq!(got, *status, "status of period {k}");
        if let Some(r) = reject {
            assert_eq!(
                lp.counters().rejected[*r as usize],
                1,
                "{r:?} counted in period {k}"
            );
        }
    }
    let rejected: u64 = lp.counters().rejected.iter().sum();
    assert_eq!(rejected, 5, "every bad input counted once");
    assert!(
        lp.log()
            .rows()
            .iter()
            .all(|r| r.command.u[0].is_finite() && r.q.iter().all(|x| x.is_finite())),
        "no bad number reached the actuators or the state"
    );
}
