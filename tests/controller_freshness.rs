//! The controller's freshness without a shared clock (docs/protocol.md, "Freshness without a
//! shared clock"), driven cycle by cycle on a synthetic clock with the real ports: a backlog
//! delivered after an outage is refused as aged until a current state arrives; a cycle that
//! wakes periods late takes the current state and the next cycle accepts the next one (the
//! regression of a run whose controller refused every state after one late wake-up); a sender
//! that lost periods for good is refused once, then followed; the last state of a burst that
//! nothing newer follows is taken a cycle later (a lagging plant that caught up and ended). And
//! the stale timing, exactly: the cycle on which the newest state becomes stale, the open-loop
//! grace periods, the cycle on which the safe input is commanded (status and input as
//! published), and the stale episode's log.

mod common;

use funnelrt_controller::process::{self as ctrl, ControllerLoop, LoopModel};
use funnelrt_shared::model::{Model as _, Vector};
use funnelrt_shared::msg::{ControlInput, StateMsg};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::services::{self, Latest, Sender};
use funnelrt_shared::signals::{ControlStatus, Measurement};
use funnelrt_shared::time::Nanos;

const T: i64 = 1_000_000;

/// What one cycle published, as the plant receives it.
struct Published {
    /// The law ran on a new state in this cycle.
    law_ran: bool,
    /// The status bits of the published input.
    status: ControlStatus,
    /// The published input (its first two entries: the five-bar's two motors).
    u: [f64; 2],
}

/// Runs `script` against a controller loop (stale after 3 periods, no grace) and a state
/// publisher of one session; `script` gets a function publishing state `seq` and one running
/// the cycle at grid index `j` woken `late` periods after its deadline, returning whether the
/// law ran; and the loop's aged-state count at the end.
fn with_loop(
    test: &str,
    script: impl FnOnce(&dyn Fn(u64), &mut dyn FnMut(i64, f64) -> bool),
) -> u64 {
    with_loop_of(test, 0, [0.0; 2], |publish, cycle| {
        script(publish, &mut |j, late| cycle(j, late).law_ran)
    })
    .0
}

/// As [`with_loop`] with `grace` open-loop periods and the safe input `safe`; the cycle
/// function returns what the cycle published (read by a plant-side subscriber). Returns the
/// aged-state count and the stale episodes as `(detected_cycle, recovered_cycle,
/// deadline_misses)`.
fn with_loop_of(
    test: &str,
    grace: u32,
    safe: [f64; 2],
    script: impl FnOnce(&dyn Fn(u64), &mut dyn FnMut(i64, f64) -> Published),
) -> (u64, Vec<(u64, Option<u64>, u64)>) {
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
            stale_grace_periods: grace,
            safe_input: Vector::from(safe),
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
    let inputs = Latest::<ControlInput>::open(&node, &prefix).unwrap();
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
        let outcome = lp.cycle(deadline, wake, || wake);
        let input = inputs
            .newest()
            .unwrap()
            .expect("the cycle published an input");
        assert_eq!(
            input.status, outcome.status.0,
            "the published status is the cycle's"
        );
        Published {
            law_ran: outcome.law_ran,
            status: outcome.status,
            u: [input.u[0], input.u[1]],
        }
    };
    script(&publish, &mut cycle);
    let episodes = lp
        .stale_log()
        .episodes()
        .iter()
        .map(|e| (e.detected_cycle, e.recovered_cycle, e.deadline_misses))
        .collect();
    (lp.counters().aged_states, episodes)
}

#[test]
fn a_state_becomes_stale_exactly_stale_periods_after_it_was_received_and_the_safe_input_follows_the_grace()
 {
    const SAFE: [f64; 2] = [0.25, -0.5];
    let (aged, episodes) = with_loop_of("fresh_stale_timing", 2, SAFE, |publish, cycle| {
        for k in 0..=10 {
            publish(k);
            let c = cycle(k as i64, 0.01);
            assert!(c.law_ran && !c.status.contains(ControlStatus::STALE_MEASUREMENT));
        }
        // State 10 was received at cycle 10: cycles 11 and 12 hold the law's command (age 1
        // and 2 periods, below stale_periods = 3).
        for j in 11..=12 {
            let c = cycle(j, 0.01);
            assert!(!c.law_ran, "cycle {j}");
            assert!(
                !c.status.contains(ControlStatus::STALE_MEASUREMENT),
                "cycle {j}: age {} periods is fresh",
                j - 10
            );
            assert_ne!(c.u, SAFE, "cycle {j} holds the law's command");
        }
        // Cycle 13: age 3 periods = stale_periods: stale, in the grace (open loop) for 2
        // periods: cycles 13 and 14.
        for j in 13..=14 {
            let c = cycle(j, 0.01);
            assert!(
                c.status.contains(ControlStatus::STALE_MEASUREMENT)
                    && c.status.contains(ControlStatus::OPEN_LOOP),
                "cycle {j}: stale and open loop, status {:?}",
                c.status
            );
            assert_ne!(c.u, SAFE, "cycle {j}: the feedforward, not the safe input");
        }
        // Cycle 15: age 5 = stale_periods + grace: the safe input, feedback off.
        for j in 15..=17 {
            let c = cycle(j, 0.01);
            assert!(
                c.status.contains(ControlStatus::STALE_MEASUREMENT)
                    && !c.status.contains(ControlStatus::OPEN_LOOP),
                "cycle {j}: {:?}",
                c.status
            );
            assert_eq!(c.u, SAFE, "cycle {j} commands the safe input");
        }
        // A state again at cycle 18: the episode ends there.
        publish(18);
        let c = cycle(18, 0.01);
        assert!(c.law_ran && !c.status.contains(ControlStatus::STALE_MEASUREMENT));
    });
    assert_eq!(aged, 0);
    assert_eq!(episodes, vec![(13, Some(18), 0)]);
}

#[test]
fn a_stale_episode_counts_the_deadline_misses_within_it_only() {
    let (_, episodes) = with_loop_of("fresh_stale_misses", 0, [0.0; 2], |publish, cycle| {
        for k in 0..=5 {
            publish(k);
            // Cycle 2 publishes more than a period late: a miss before any episode.
            let late = if k == 2 { 1.5 } else { 0.01 };
            assert!(cycle(k as i64, late).law_ran);
        }
        for j in 6..=7 {
            cycle(j, 0.01);
        }
        // Stale from cycle 8 (state 5 received at cycle 5, stale_periods 3); cycles 9 and 11
        // publish late: two misses in the episode.
        for j in 8..=12 {
            let late = if j == 9 || j == 11 { 1.5 } else { 0.01 };
            assert!(
                cycle(j, late)
                    .status
                    .contains(ControlStatus::STALE_MEASUREMENT)
            );
        }
        publish(13);
        assert!(cycle(13, 0.01).law_ran);
        // After the recovery, a miss belongs to no episode.
        cycle(14, 1.5);
    });
    assert_eq!(episodes, vec![(8, Some(13), 2)]);
}

#[test]
fn without_grace_the_safe_input_comes_on_the_cycle_the_state_becomes_stale() {
    const SAFE: [f64; 2] = [0.125, 0.0];
    let (_, episodes) = with_loop_of("fresh_stale_no_grace", 0, SAFE, |publish, cycle| {
        for k in 0..=5 {
            publish(k);
            assert!(cycle(k as i64, 0.01).law_ran);
        }
        for j in 6..=7 {
            let c = cycle(j, 0.01);
            assert!(
                !c.status.contains(ControlStatus::STALE_MEASUREMENT),
                "cycle {j}"
            );
        }
        let c = cycle(8, 0.01);
        assert!(
            c.status.contains(ControlStatus::STALE_MEASUREMENT)
                && !c.status.contains(ControlStatus::OPEN_LOOP),
            "{:?}",
            c.status
        );
        assert_eq!(c.u, SAFE);
    });
    assert_eq!(episodes, vec![(8, None, 0)]);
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
