//! The controller's freshness without a shared clock (docs/protocol.md, "Freshness without a
//! shared clock"), driven cycle by cycle on a synthetic clock with the real ports: a backlog
//! delivered after an outage is refused as aged until a current state arrives; a cycle that
//! wakes periods late takes the current state and the next cycle accepts the next one (the
//! regression of a run whose controller refused every state after one late wake-up); a sender
//! that lost periods for good is refused once, then followed; the last state of a burst that
//! nothing newer follows is taken a cycle later (a lagging plant that caught up and ended).

mod common;

use funnelrt_controller::process::{self as ctrl, ControllerLoop, LoopModel};
use funnelrt_shared::model::{Model as _, Vector};
use funnelrt_shared::msg::StateMsg;
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::services::{self, Sender};
use funnelrt_shared::signals::Measurement;
use funnelrt_shared::time::Nanos;

const T: i64 = 1_000_000;

/// Runs `script` against a controller loop (stale after 3 periods, no grace) and a state
/// publisher of one session; `script` gets a function publishing state `seq` and one running
/// the cycle at grid index `j` woken `late` periods after its deadline, returning whether the
/// law ran; and the loop's aged-state count at the end.
fn with_loop(
    test: &str,
    script: impl FnOnce(&dyn Fn(u64), &mut dyn FnMut(i64, f64) -> bool),
) -> u64 {
    let scenario = Scenario::load(common::scenario("b-mismatch.toml")).unwrap();
    let System::FiveBar { model, rest, .. } = &scenario.system else {
        panic!("B-mismatch is a five-bar scenario");
    };
    let mut y = Vector::<2>::zeros();
    model.output(rest, &mut y);
    let prefix = common::unique_prefix(test);
    let best = common::BestFiveBarLaw::of(&scenario);
    let mut law = best.build(&scenario);
    let (_node, ports) = ctrl::open_ports(&format!("{test}_controller"), &prefix).unwrap();
    let mut lp = ControllerLoop::new(
        LoopModel {
            period: Nanos(T),
            stale_periods: 3,
            stale_grace_periods: 0,
            safe_input: Vector::zeros(),
            state_bound: 1e3,
            t_end: Nanos(i64::MAX),
        },
        law.as_mut(),
        ports,
        7,
        1000,
    );
    let node = services::create_node(&format!("{test}_plant")).unwrap();
    let tx = Sender::<StateMsg>::open(&node, &prefix).unwrap();
    let publish = |seq: u64| {
        let meas = Measurement::<5, 2> {
            t: Nanos(seq as i64 * T),
            q: *rest,
            v: Vector::zeros(),
            y,
        };
        let mut msg = StateMsg::from_measurement(&meas, &Vector::zeros());
        msg.session = 99;
        msg.seq = seq;
        // A clock of another host: the controller must not use it.
        msg.stamp = Nanos(-123_456_789_000 + seq as i64 * T);
        tx.send(&msg).unwrap();
    };
    let start = Nanos(1_000_000_000);
    let mut cycle = |j: i64, late: f64| {
        let deadline = start + Nanos(j * T);
        let wake = deadline + Nanos((late * T as f64) as i64);
        lp.cycle(deadline, wake, || wake).law_ran
    };
    script(&publish, &mut cycle);
    lp.counters().aged_states
}

/// States 0..=10 on time, an outage of 20 periods, then a backlog at once whose newest, state
/// 25 six periods behind, is refused as aged at cycle 31.
fn on_time_then_a_backlog(publish: &dyn Fn(u64), cycle: &mut dyn FnMut(i64, f64) -> bool) {
    for k in 0..=10 {
        publish(k);
        assert!(cycle(k as i64, 0.01), "state {k} on time");
    }
    for j in 11..=30 {
        assert!(!cycle(j, 0.01), "the outage");
    }
    for k in 11..=25 {
        publish(k);
    }
    assert!(!cycle(31, 0.01), "state 25 is aged: refused");
}

#[test]
fn a_backlog_after_an_outage_is_refused_as_aged_until_a_current_state_arrives() {
    let aged = with_loop("fresh_backlog", |publish, cycle| {
        on_time_then_a_backlog(publish, cycle);
        // Then the current state.
        publish(31);
        assert!(cycle(32, 0.01), "state 31 is current");
        publish(32);
        assert!(cycle(33, 0.01));
    });
    assert_eq!(aged, 1);
}

#[test]
fn after_a_cycle_that_woke_periods_late_the_next_states_are_accepted() {
    let aged = with_loop("fresh_late_wake", |publish, cycle| {
        for k in 0..=10 {
            publish(k);
            assert!(cycle(k as i64, 0.01));
        }
        // Cycle 11 wakes 5.5 periods late; the plant published on its grid meanwhile.
        for k in 11..=16 {
            publish(k);
        }
        assert!(cycle(11, 5.5), "the late cycle takes the current state 16");
        // The loop then skips to the next deadline of its grid, 17.
        for j in 17..=25 {
            publish(j as u64);
            assert!(cycle(j, 0.01), "state {j} after the late wake-up");
        }
    });
    assert_eq!(aged, 0);
}

#[test]
fn a_sender_that_lost_periods_for_good_is_refused_once_then_followed() {
    let aged = with_loop("fresh_shifted", |publish, cycle| {
        for k in 0..=10 {
            publish(k);
            assert!(cycle(k as i64, 0.01));
        }
        for j in 11..=16 {
            assert!(!cycle(j, 0.01));
        }
        // The plant lost 6 periods: state 11 comes at cycle 17, 12 at 18, ...
        publish(11);
        assert!(!cycle(17, 0.01), "state 11, 6 periods behind, is refused");
        for j in 18..=30 {
            publish(j as u64 - 6);
            assert!(
                cycle(j, 0.01),
                "state {} advances with the clock: followed",
                j - 6
            );
        }
    });
    assert_eq!(aged, 1);
}

/// The regression of runs whose lagging plant published its last states in a burst and ended:
/// the controller refused the last one as aged and ran stale until its cycle limit (exit 1).
#[test]
fn the_last_state_of_a_burst_that_nothing_newer_follows_is_taken_a_cycle_later() {
    let aged = with_loop("fresh_burst_end", |publish, cycle| {
        on_time_then_a_backlog(publish, cycle);
        assert!(cycle(32, 0.01), "nothing newer came: state 25 is taken");
        assert!(!cycle(33, 0.01), "and only once");
    });
    assert_eq!(aged, 1);
}
