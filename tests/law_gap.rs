//! A gap in the measurements, in process and without a clock: B-mismatch (10 s horizon) in
//! closed loop with the ff+fb law until 4 s, then the plant runs `gap` periods on the safe
//! (zero) input — what a paused plant catches up on, or a plant whose controller is paused —
//! and the law resumes on the state the gap left (`docs/faults.md` §1–§2). Deterministic, so
//! the input bound and the loop's recovery are asserted here for every gap length; the
//! two-process runs of `tests/hil_outage.rs` check the same through the real transport. The
//! resume, the re-plan and every step after it run under the counting allocator: none
//! allocates.

mod common;

use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_shared::model::Vector;
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;

#[global_allocator]
static ALLOC: CountingAllocator = CountingAllocator;

/// Plant time of the gap's start (s): the reference is at rest, the 0.02 N·m disturbance on.
const GAP_AT: f64 = 4.0;

/// The bound on ‖u‖ (N·m) the goal of issue 27 sets for every step from the gap on, for every
/// gap length here. Before the re-planned start widened the chains' funnel on the plan's
/// offset (`docs/faults.md` §2) the 500 ms and 1 s gaps reached 0.93 and 1.03 N·m.
const MAX_INPUT: f64 = 0.5;

/// What a run with a gap did after it.
#[derive(Debug)]
struct AfterGap {
    /// max ‖u‖ from the resume to the end (N·m).
    max_input: f64,
    /// True ‖y − y_ref‖ at the resume (m).
    error_at_resume: f64,
    /// max true ‖y − y_ref‖ from the resume on (m).
    max_error: f64,
    /// Time from which the true error stays inside the prescribed funnel (s).
    back_inside_at: f64,
    /// max over the last second of the true error against the prescribed radius.
    final_share: f64,
    /// When ‖u‖ was largest (s).
    max_input_at: f64,
    /// max radius the law reported against the prescribed one (the re-opened funnel).
    opened_by: f64,
    /// Heap allocations from the resume to the end (the law and the simulated plant).
    allocations: usize,
}

/// Short gaps during the re-entry, as a loaded machine makes them: from `first` s after the
/// resume, every `every` s, the plant holds the last input for `periods` periods while the law
/// does not run, and the law then resumes again.
#[derive(Clone, Copy, Debug)]
struct ShortGaps {
    first: f64,
    every: f64,
    periods: usize,
    /// Whether the law is told of each gap ([`funnelrt_controller::ControlLaw::resume`]), as the
    /// controller process does when the plant's time jumps by more than its stale limit.
    resume: bool,
    /// Whether the plant applies its safe (zero) input during the gap, as it does once no
    /// fresh input came within its input timeout, instead of holding the last one.
    safe: bool,
}

fn run_with_gap(gap_periods: usize) -> AfterGap {
    run_with_gaps(GAP_AT, gap_periods, None)
}

fn run_with_gaps(gap_at: f64, gap_periods: usize, short: Option<ShortGaps>) -> AfterGap {
    let dir = common::out_dir(&format!("law_gap_{gap_periods}"));
    let path = common::with_horizon("b-mismatch.toml", 10.0, &dir);
    let scenario = Scenario::load(&path).expect("scenario");
    let System::FiveBar { model, plant, rest } = &scenario.system else {
        panic!("B-mismatch is a five-bar scenario");
    };
    let best = common::BestFiveBarLaw::of(&scenario);
    let mut law = best.build(&scenario);
    let ff = best.table.as_ref().map(|t| t.initial_state::<5>());
    let (q, v) = fivebar_initial(model, plant, rest, &scenario.plant.initial, ff).unwrap();
    let start = PlantState {
        t: Nanos::from_secs_f64(scenario.horizon[0]),
        q,
        v,
    };
    let mut sim =
        SimulatedPlant::new(*plant, &PlantConfig::from_spec(&scenario.plant), start).unwrap();
    let period = Nanos::from_secs_f64(scenario.control_period());
    let dt = scenario.control_period();
    let steps = |secs: f64| (secs / dt).round() as usize;
    let funnel = scenario.funnel;
    let error = |sim: &SimulatedPlant<_, 5, 2, 2>| {
        let t = sim.state().t.as_secs_f64();
        (sim.truth().y - best.reference.evaluate(t)[0]).norm()
    };
    let mut meas = Measurement::default();
    let mut cmd = Command::default();
    for _ in 0..steps(gap_at) {
        sim.measure(&mut meas);
        law.step(&meas, &mut cmd);
        sim.step(&cmd.u, period).expect("plant step");
    }
    for _ in 0..gap_periods {
        sim.step(&Vector::<2>::zeros(), period).expect("plant step");
    }
    let before = allocations();
    assert!(before > 0, "the counter counts (the setup allocated)");
    if gap_periods > 0 {
        law.resume();
    }
    let mut after = AfterGap {
        max_input: 0.0,
        max_input_at: f64::NAN,
        error_at_resume: error(&sim),
        max_error: 0.0,
        back_inside_at: f64::NAN,
        final_share: 0.0,
        opened_by: 1.0,
        allocations: 0,
    };
    let end = scenario.horizon[1];
    let resumed_at = sim.state().t.as_secs_f64();
    let mut next_short = short.map(|g| resumed_at + g.first);
    while sim.state().t.as_secs_f64() < end - 0.5 * dt {
        let t = sim.state().t.as_secs_f64();
        if let (Some(g), Some(at)) = (short, next_short)
            && t >= at
        {
            next_short = Some(at + g.every);
            let input = if g.safe { Vector::<2>::zeros() } else { cmd.u };
            for _ in 0..g.periods {
                sim.step(&input, period).expect("plant step");
            }
            if g.resume {
                law.resume();
            }
            continue;
        }
        let e = error(&sim);
        let rho = funnel.radius(t);
        if e >= rho || after.back_inside_at.is_nan() {
            after.back_inside_at = if e >= rho { f64::NAN } else { t };
        }
        if t >= end - 1.0 {
            after.final_share = after.final_share.max(e / rho);
        }
        after.max_error = after.max_error.max(e);
        sim.measure(&mut meas);
        law.step(&meas, &mut cmd);
        if let Some(tracking) = cmd.tracking {
            after.opened_by = after.opened_by.max(tracking.funnel / rho);
        }
        if cmd.u.norm() > after.max_input {
            after.max_input = cmd.u.norm();
            after.max_input_at = t;
        }
        sim.step(&cmd.u, period).expect("plant step");
    }
    after.allocations = allocations() - before;
    println!("gap of {gap_periods} periods at t = {gap_at} s: {after:?}");
    after
}

/// The checks every gap shares: no allocation from the resume on, ‖u‖ within `max_input`, the true error
/// back inside the prescribed funnel well before the end and deep inside it over the last
/// second (the loop kept, not merely bounded).
fn recovers(gap_periods: usize, max_input: f64) -> AfterGap {
    let a = run_with_gap(gap_periods);
    assert_eq!(a.allocations, 0, "the resumed steps allocated: {a:?}");
    assert!(a.max_input <= max_input, "‖u‖ above {max_input} N·m: {a:?}");
    assert!(
        a.back_inside_at < 8.0,
        "the error did not re-enter the funnel for good by 8 s: {a:?}"
    );
    assert!(a.final_share < 0.5, "the loop did not settle: {a:?}");
    a
}

#[test]
fn a_200_ms_gap_resumes_with_a_small_input() {
    recovers(200, MAX_INPUT);
}

/// A gap that leaves the error outside the prescribed funnel (ε∞ = 2 mm at 4 s): re-planned,
/// with the plan's widened funnel reported, and recovered within [`MAX_INPUT`].
fn replanned(gap_periods: usize) {
    let a = recovers(gap_periods, MAX_INPUT);
    assert!(
        a.error_at_resume > 0.002,
        "the gap left the funnel (the case under test): {a:?}"
    );
    assert!(
        a.opened_by > 2.0,
        "the re-planned funnel is reported: {a:?}"
    );
}

#[test]
fn a_500_ms_gap_is_replanned_and_reenters_the_funnel() {
    replanned(500);
}

#[test]
fn a_1_s_gap_is_replanned_and_keeps_the_loop() {
    replanned(1000);
}

/// A 1 s gap, and during the re-entry the loaded machine's own gaps: 4 periods on the held
/// input, each followed by a resume, every 50 ms from 0.1 s after the first resume on (in two
/// processes under a load average of 11 the controller counted ~400 resumes per run). The loop
/// is kept within the same input bound as without them: the resumes at short gaps are not what
/// lost the 1 s pauses in two processes under load (`docs/faults.md` §5).
#[test]
fn short_gaps_during_the_reentry_after_a_1_s_gap_keep_the_loop() {
    let gaps = ShortGaps {
        first: 0.1,
        every: 0.05,
        periods: 4,
        resume: true,
        safe: false,
    };
    let a = run_with_gaps(GAP_AT, 1000, Some(gaps));
    assert_eq!(a.allocations, 0, "the resumed steps allocated: {a:?}");
    assert!(a.max_error < 0.1, "the loop was lost: {a:?}");
    assert!(a.max_input <= MAX_INPUT, "‖u‖ above {MAX_INPUT} N·m: {a:?}");
    assert!(a.final_share < 0.5, "the loop did not settle: {a:?}");
}

/// Gaps of 1–4 periods throughout the run (every 17.3 ms from 0.2 s, through the motion), as
/// a loaded machine makes them: the plant holds the last input while the law misses states,
/// told of the gap (the controller resumes the law when the plant's time jumped by more than
/// its stale limit) or not. The input stays within a quarter above the gap-free run's and the
/// error inside the funnel. Before the observers' fixed points were made independent of the
/// step (`docs/faults.md` §2), a 3-period gap during the motion commanded 1.55 N·m for one
/// step (0.99 N·m when resumed; the gap-free run's max is 0.10 N·m).
#[test]
fn gaps_of_a_few_periods_during_the_motion_keep_the_input_small() {
    let free = run_with_gaps(0.2, 0, None);
    for periods in 1..=4 {
        for resume in [false, true] {
            let gaps = ShortGaps {
                first: 0.0,
                every: 0.0173,
                periods,
                resume,
                safe: false,
            };
            let a = run_with_gaps(0.2, 0, Some(gaps));
            let case = format!("{periods}-period gaps, resumed: {resume}");
            assert_eq!(a.allocations, 0, "{case}: the steps allocated");
            assert!(
                a.max_input <= 1.25 * free.max_input,
                "{case}: max ‖u‖ {:.4} N·m at {:.3} s against {:.4} N·m without gaps",
                a.max_input,
                a.max_input_at,
                free.max_input
            );
            assert!(
                a.final_share < 0.5,
                "{case}: the loop did not settle: {a:?}"
            );
            assert!(
                a.back_inside_at <= 0.21,
                "{case}: the error left the funnel: {a:?}"
            );
        }
    }
}

/// The plant's safe (zero) input for 10, 20 and [`common::SAFE_STRETCH_PERIODS`] periods every
/// 250 ms through the whole run, each followed by a resume: what a starved controller leaves a
/// plant that has stopped waiting for its inputs. The loop is kept within the input bound of
/// issue 27 (60 periods reached 1.71 N·m). `tests/hil_outage.rs` asserts its input bound on
/// two-process runs whose load left no longer stretch than this outside the pause.
#[test]
fn the_plants_safe_input_for_up_to_40_periods_during_the_motion_keeps_the_loop() {
    for periods in [10, 20, common::SAFE_STRETCH_PERIODS] {
        let gaps = ShortGaps {
            first: 0.0,
            every: 0.25,
            periods,
            resume: true,
            safe: true,
        };
        let a = run_with_gaps(0.2, 0, Some(gaps));
        let case = format!("{periods} periods of the safe input every 250 ms");
        assert_eq!(a.allocations, 0, "{case}: the steps allocated");
        assert!(
            a.max_input <= MAX_INPUT,
            "{case}: ‖u‖ above {MAX_INPUT} N·m: {a:?}"
        );
        assert!(
            a.back_inside_at < 0.25,
            "{case}: the error left the funnel: {a:?}"
        );
        assert!(
            a.final_share < 0.5,
            "{case}: the loop did not settle: {a:?}"
        );
    }
}
