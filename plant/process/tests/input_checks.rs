//! The plant side of the checks: inputs that are non-finite, beyond the actuator bound, of the
//! wrong schema or dimension, or going backwards within a controller session are rejected,
//! counted and never applied; the plant holds the last valid input until its timeout, then
//! applies the safe input. In-process plant loop on real iceoryx2 ports, clock as data.

use std::path::PathBuf;

use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};
use funnelrt_plant_process::{self as plant_process, PlantLoop, PlantLoopModel};
use funnelrt_shared::model::Vector;
use funnelrt_shared::model::car::Car;
use funnelrt_shared::msg::{ControlInput, NO_SEQ, PlantStatus, Reject};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::services::{self, Sender};
use funnelrt_shared::signals::Command;
use funnelrt_shared::time::Nanos;

/// Runs `body` on an in-process A1 plant loop (period 1 ms, safe input −0.5, input bound 10)
/// with the input timeout `timeout_periods` periods, and a sender of controller inputs to it.
fn with_plant_loop(
    test: &str,
    timeout_periods: i64,
    body: impl FnOnce(&mut PlantLoop<'_, 2, 1, SimulatedPlant<Car, 2, 0, 1>>, &Sender<ControlInput>),
) {
    let scenario =
        Scenario::load(PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../scenarios/a1.toml"))
            .unwrap();
    let System::Car { plant, .. } = &scenario.system else {
        panic!("A1 is a car scenario")
    };
    // A service prefix no other test or run uses: the test's name and the pid.
    let prefix = format!("funnelrt-test/{test}-{}", std::process::id());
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
    let (_node, ports) = plant_process::open_ports(&format!("{test}_plant"), &prefix).unwrap();
    let mut lp = PlantLoop::new(
        PlantLoopModel {
            period: PERIOD,
            input_timeout: PERIOD.times(timeout_periods),
            safe_input: Vector::<1>::new(SAFE),
            input_bound: 10.0,
        },
        &mut sim,
        ports,
        7,
        100,
    );
    let controller_node = services::create_node(&format!("{test}_controller")).unwrap();
    let tx = Sender::<ControlInput>::open(&controller_node, &prefix).unwrap();
    body(&mut lp, &tx);
}

/// The hold interval of [`with_plant_loop`].
const PERIOD: Nanos = Nanos(1_000_000);

/// The safe input of [`with_plant_loop`].
const SAFE: f64 = -0.5;

/// A valid input of session 5 with sequence number `seq`, answering state `state_seq`.
fn input(seq: u64, state_seq: u64, u: f64) -> ControlInput {
    let mut msg = ControlInput::from_command(&Command::<1> {
        u: Vector::<1>::new(u),
        ..Command::default()
    });
    msg.session = 5;
    msg.seq = seq;
    msg.state_seq = state_seq;
    msg
}

/// The start of period `k` on the test's clock.
fn at(k: i64) -> Nanos {
    Nanos(1_000_000_000) + PERIOD.times(k)
}

#[test]
fn bad_inputs_are_rejected_counted_and_never_applied_and_silence_leads_to_the_safe_input() {
    with_plant_loop("input_checks", 3, |lp, tx| {
        let input = |seq: u64, u: f64| input(seq, seq, u);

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
    });
}

#[test]
fn an_input_answering_no_state_is_held_for_the_timeout_and_then_replaced_by_the_safe_input() {
    // An input with state_seq = NO_SEQ (a controller that answers no particular state) cannot
    // age by sequence number: only the time since it arrived can retire it. Timeout 4 periods:
    // it arrives half a period into period 0, is held through period 4 (4 periods old at the
    // read) and replaced by the safe input from period 5 on, however long the silence lasts.
    with_plant_loop("input_timeout", 4, |lp, tx| {
        for k in 0..10i64 {
            let published = lp.publish_state(k as u64, || at(k));
            if k == 0 {
                tx.send(&input(0, NO_SEQ, 1.25)).unwrap();
            }
            let status = lp
                .apply_and_step(published, at(k) + Nanos(500_000), true)
                .unwrap();
            let row = lp.log().rows().last().copied().unwrap();
            if k <= 4 {
                assert_eq!(row.command.u[0], 1.25, "held in period {k}");
                assert_eq!(row.input_seq, 0, "period {k}");
                assert!(
                    !status.contains(PlantStatus::SAFE_INPUT),
                    "period {k}: {status:?}"
                );
            } else {
                assert_eq!(row.command.u[0], SAFE, "safe input in period {k}");
                assert_eq!(row.input_seq, NO_SEQ, "period {k}");
                assert!(
                    status.contains(PlantStatus::SAFE_INPUT),
                    "period {k}: {status:?}"
                );
            }
        }
        let counters = lp.counters();
        assert_eq!(counters.safe_steps, 5);
        assert_eq!(
            counters.aged_inputs, 0,
            "retired by time, not by sequence number"
        );
    });
}

#[test]
fn an_input_that_answers_a_state_older_than_the_timeout_is_aged_however_recent_its_arrival() {
    // Timeout 4 periods, so at most 4 states of lag. The inputs arrive in the period they are
    // read; only their sequence number tells that they were held up on the way.
    with_plant_loop("input_ageing", 4, |lp, tx| {
        // (period, state answered, input applied, counted as aged)
        let cases = [
            (10, 5, SAFE, true),
            (11, 7, 2.0, false),
            (12, 12, 3.0, false),
        ];
        for (i, (k, answered, u, aged)) in cases.into_iter().enumerate() {
            let published = lp.publish_state(k as u64, || at(k));
            tx.send(&input(i as u64, answered, u)).unwrap();
            let status = lp
                .apply_and_step(published, at(k) + Nanos(500_000), true)
                .unwrap();
            let row = lp.log().rows().last().copied().unwrap();
            assert_eq!(row.command.u[0], u, "period {k}");
            assert_eq!(status.contains(PlantStatus::SAFE_INPUT), aged, "period {k}");
            assert_eq!(
                status.contains(PlantStatus::LATE_INPUT),
                !aged && answered != k as u64,
                "period {k}: {status:?}"
            );
            assert_eq!(lp.counters().aged_inputs, 1, "after period {k}");
        }
    });
}

#[test]
fn an_infinite_input_is_refused_as_non_finite_not_as_out_of_range() {
    // ±∞ is beyond every bound too; the reason counted must still be the non-finite value.
    with_plant_loop("input_infinite", 3, |lp, tx| {
        for (k, u) in [(0i64, f64::INFINITY), (1, f64::NEG_INFINITY)] {
            let published = lp.publish_state(k as u64, || at(k));
            tx.send(&input(k as u64, k as u64, u)).unwrap();
            let status = lp
                .apply_and_step(published, at(k) + Nanos(500_000), true)
                .unwrap();
            assert!(status.contains(PlantStatus::INPUT_REJECTED), "{status:?}");
            assert_eq!(lp.log().rows().last().unwrap().command.u[0], SAFE);
        }
        let rejected = lp.counters().rejected;
        assert_eq!(rejected[Reject::NonFinite as usize], 2);
        assert_eq!(rejected[Reject::OutOfRange as usize], 0);
    });
}
