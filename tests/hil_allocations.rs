//! Zero heap allocations per cycle in steady state, IPC included: the real loop bodies of the
//! controller ([`ControllerLoop::cycle`], [`ControllerLoop::cycle_on_new_state`]) and the plant ([`PlantLoop::publish_state`],
//! [`PlantLoop::apply_and_step`]) on real iceoryx2 ports, B-mismatch plant, the best law of this
//! build, counted by a global allocator after a warm-up. The stale-state path (plant silent)
//! and the rejection path are counted too.

mod common;

use std::alloc::{GlobalAlloc, Layout, System as SystemAllocator};
use std::cell::Cell;

use funnelrt_controller::process::{self as ctrl, ControllerLoop, LoopModel};
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};
use funnelrt_plant_process::{self as plant_process, PlantLoop, PlantLoopModel};
use funnelrt_shared::model::Vector;
use funnelrt_shared::msg::{SCHEMA_VERSION, StateMsg};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::services::{self, Channel, Sender, Wakeup, WakeupListener};
use funnelrt_shared::signals::ControlStatus;
use funnelrt_shared::time::Nanos;
use funnelrt_shared::timing::Timing;

struct Counting;

thread_local! {
    static ALLOCATIONS: Cell<u64> = const { Cell::new(0) };
}

fn count() {
    // `try_with`: allocations during thread teardown are not ours to count.
    let _ = ALLOCATIONS.try_with(|c| c.set(c.get() + 1));
}

// SAFETY: forwards to the system allocator; only counts.
unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { SystemAllocator.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        count();
        unsafe { SystemAllocator.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        count();
        unsafe { SystemAllocator.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { SystemAllocator.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static GLOBAL: Counting = Counting;

/// Allocations made by the calling thread so far.
fn allocations() -> u64 {
    ALLOCATIONS.with(Cell::get)
}

#[test]
fn the_bounded_wakeup_wait_allocates_nothing_and_times_out_without_a_notification() {
    let prefix = common::unique_prefix("wakeup");
    let node = services::create_node("wakeup_test").unwrap();
    let notifier = Wakeup::open(&node, &prefix, Channel::PlantState).unwrap();
    let listener = WakeupListener::open(&node, &prefix, Channel::PlantState).unwrap();
    for _ in 0..10 {
        notifier.notify().unwrap();
        assert!(listener.wait(Nanos(10_000_000)).unwrap());
    }
    let before = allocations();
    let mut woken = 0;
    for _ in 0..1000 {
        notifier.notify().unwrap();
        woken += u32::from(listener.wait(Nanos(10_000_000)).unwrap());
    }
    let allocs = allocations() - before;
    assert_eq!(woken, 1000, "every notification wakes the listener");
    assert!(
        !listener.wait(Nanos(1_000_000)).unwrap(),
        "no notification: timed out"
    );
    assert_eq!(allocs, 0, "allocations in 1000 notify + bounded waits");
}

#[test]
fn controller_and_plant_loop_bodies_with_ipc_allocate_nothing_per_cycle() {
    let scenario = Scenario::load(common::scenario("b-mismatch.toml")).expect("scenario");
    let System::FiveBar { model, plant, rest } = &scenario.system else {
        panic!("B-mismatch is a five-bar scenario");
    };
    let timing = Timing::of(&scenario);
    let prefix = common::unique_prefix("alloc");

    // Plant side, in this process.
    let initial = fivebar_initial(model, plant, rest, &scenario.plant.initial, None).unwrap();
    let mut sim = SimulatedPlant::new(
        *plant,
        &PlantConfig::from_spec(&scenario.plant),
        PlantState {
            t: timing.t0,
            q: initial.0,
            v: initial.1,
        },
    )
    .unwrap();
    let (_plant_node, plant_ports) = plant_process::open_ports("alloc_plant", &prefix).unwrap();
    let mut plant_loop = PlantLoop::new(
        PlantLoopModel {
            period: timing.period,
            input_timeout: timing.period.times(5),
            safe_input: Vector::zeros(),
            input_bound: 1e3,
        },
        &mut sim,
        plant_ports,
        11,
        timing.samples(),
    );

    // Controller side, in this process, with the best law of this build.
    let best = common::BestFiveBarLaw::of(&scenario);
    let choice = best.choice;
    let mut law = best.build(&scenario);
    let (_ctrl_node, ctrl_ports) = ctrl::open_ports("alloc_controller", &prefix).unwrap();
    let mut ctrl_loop = ControllerLoop::new(
        LoopModel {
            period: timing.period,
            stale_periods: 3,
            stale_grace_periods: 3,
            safe_input: Vector::zeros(),
            state_bound: 1e3,
            t_end: Nanos(i64::MAX),
        },
        law.as_mut(),
        ctrl_ports,
        22,
        4000,
    );
    // A second publisher on the state channel, for the rejection path.
    let (_garbage_node, garbage) = {
        let node = services::create_node("alloc_garbage").unwrap();
        let tx = Sender::<StateMsg>::open(&node, &prefix).unwrap();
        (node, tx)
    };

    // Time is data: a synthetic clock drives both loops (plant publishes at k·T, controller
    // wakes at k·T + T/4, plant reads the input at k·T + T/2), so the test needs no sleeping.
    let period = timing.period;
    let base = Nanos(1_000_000_000);
    let at = |k: u64, quarter: i64| base + period.times(k as i64) + Nanos(period.0 * quarter / 4);
    let mut k = 0u64;
    let closed_loop = |n: u64,
                       k: &mut u64,
                       plant_loop: &mut PlantLoop<'_, 5, 2, _>,
                       ctrl_loop: &mut ControllerLoop<'_, 5, 2, _>| {
        for _ in 0..n {
            let published = plant_loop.publish_state(*k, || at(*k, 0));
            let wake = at(*k, 1);
            let outcome = ctrl_loop.cycle(wake, wake, || wake);
            assert!(outcome.law_ran, "the controller sees every state");
            plant_loop
                .apply_and_step(published, at(*k, 2), true)
                .expect("plant step");
            *k += 1;
        }
    };

    // The counter sees this thread's allocations (the set-up above made many).
    assert!(allocations() > 0, "the counting allocator counts");
    // Warm-up: first contact on both sides, the ports' lazy connection set-up.
    closed_loop(200, &mut k, &mut plant_loop, &mut ctrl_loop);
    let before = allocations();
    closed_loop(1000, &mut k, &mut plant_loop, &mut ctrl_loop);
    let closed = allocations() - before;

    // State-triggered operation: one cycle per new state, at its arrival; nothing while no
    // new state has arrived.
    let before = allocations();
    let (mut answered, mut idle) = (0, 0);
    for _ in 0..100 {
        let published = plant_loop.publish_state(k, || at(k, 0));
        let arrival = at(k, 1);
        let outcome = ctrl_loop.cycle_on_new_state(|| arrival);
        answered += u32::from(outcome.is_some_and(|o| o.law_ran));
        idle += u32::from(ctrl_loop.cycle_on_new_state(|| arrival).is_none());
        plant_loop
            .apply_and_step(published, at(k, 2), true)
            .expect("plant step");
        let input = plant_loop.input().expect("an input");
        assert_eq!(
            (input.state_seq, input.deadline),
            (k, arrival),
            "the input answers the new state, deadline at its arrival"
        );
        k += 1;
    }
    let triggered = allocations() - before;
    assert_eq!((answered, idle), (100, 100), "one cycle per new state");

    // Stale path: the plant goes silent; the controller commands the safe input once the
    // newest state is older than 3 periods (from the third cycle on: ages 1.25, 2.25, 3.25 T).
    let before = allocations();
    let mut stale = 0;
    for _ in 0..100 {
        let wake = at(k, 1);
        let outcome = ctrl_loop.cycle(wake, wake, || wake);
        if outcome.status.contains(ControlStatus::STALE_MEASUREMENT) {
            stale += 1;
        }
        k += 1;
    }
    let stale_allocs = allocations() - before;

    // Rejection path: non-finite states on the state channel.
    let mut bad = StateMsg::from_measurement::<5, 2>(&Default::default(), &Vector::zeros());
    bad.schema_version = SCHEMA_VERSION;
    bad.session = 99;
    bad.q[0] = f64::NAN;
    let before = allocations();
    for i in 0..100 {
        bad.seq = i;
        garbage.send(&bad).unwrap();
        let wake = at(k, 1);
        ctrl_loop.cycle(wake, wake, || wake);
        k += 1;
    }
    let reject_allocs = allocations() - before;

    let counters = ctrl_loop.counters();
    println!(
        "controller law {choice}: allocations in 1000 closed-loop cycles {closed}, in 100 stale \
         cycles {stale_allocs}, in 100 rejecting cycles {reject_allocs}, in 100 state-triggered \
         cycles {triggered}"
    );
    assert_eq!(
        stale,
        100 - 2,
        "stale once older than 3 periods, then every cycle"
    );
    assert_eq!(counters.rejected_total(), 100, "every NaN state rejected");
    assert_eq!(
        closed, 0,
        "allocations per closed-loop cycle (IPC included)"
    );
    assert_eq!(stale_allocs, 0, "allocations per stale cycle");
    assert_eq!(triggered, 0, "allocations per state-triggered cycle");
    assert_eq!(reject_allocs, 0, "allocations per rejecting cycle");
}
