//! A real two-process run (`funnelrt run`: controller and plant processes over iceoryx2) of
//! B-mismatch with the best controller of this build, against `funnelrt simulate` of the same
//! scenario and controller.
//!
//! What timing jitter explains, made exact: the plant applies the input that answers the state
//! it just published unless that input arrives after its input deadline (then the period is
//! flagged LATE_INPUT and the previous input is held). So the recording must equal `simulate`
//! bit for bit up to the first late period, and the whole run must be reproduced bit for bit by
//! the plant alone replaying the inputs it logged: every difference from `simulate` is the
//! input timing, nothing else.

mod common;

use std::time::Duration;

use funnelrt_controller::choice::ControllerChoice;
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{Plant, PlantConfig, PlantState, SimulatedPlant};
use funnelrt_plant_process::read_plant_csv;
use funnelrt_shared::msg::PlantStatus;
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::timing::Timing;

fn run_csv_outputs(path: &std::path::Path) -> Vec<[f64; 2]> {
    let (header, rows) = common::csv(path);
    let y1 = common::column(&header, &rows, "y1");
    let y2 = common::column(&header, &rows, "y2");
    y1.iter()
        .zip(&y2)
        .map(|(a, b)| [a.parse().unwrap(), b.parse().unwrap()])
        .collect()
}

#[test]
fn two_process_run_of_b_mismatch_stays_in_the_funnel_and_equals_simulate_up_to_input_timing() {
    let scenario_path = common::scenario("b-mismatch.toml");
    let scenario = Scenario::load(&scenario_path).unwrap();
    let choice = ControllerChoice::FfFb;
    let dir = common::out_dir("hil_run");
    let (rt, sim) = (dir.join("rt"), dir.join("sim"));
    assert!(
        common::run_launcher(
            &scenario_path,
            &rt,
            "hil_run",
            &["--controller", choice.name()]
        ),
        "funnelrt run failed"
    );
    let mut simulate = common::start(
        common::funnelrt_bin(),
        &[
            "simulate",
            scenario_path.to_str().unwrap(),
            "--controller",
            choice.name(),
            "--out",
            sim.to_str().unwrap(),
        ],
    );
    assert!(common::wait_bounded(
        &mut simulate,
        Duration::from_secs(300)
    ));

    let summary = common::json(&rt.join("summary.json"));
    let timing = common::json(&rt.join("timing.json"));
    let y_rt = run_csv_outputs(&rt.join("run.csv"));
    let y_sim = run_csv_outputs(&sim.join("run.csv"));
    assert_eq!(y_rt.len(), y_sim.len(), "same sample grid");
    assert_eq!(summary["completed"], true);

    // Periods whose input was not the answer to the state just published.
    let log = read_plant_csv::<5, 2>(std::io::BufReader::new(
        std::fs::File::open(rt.join("plant.csv")).unwrap(),
    ))
    .unwrap();
    let off_time =
        |s: PlantStatus| s.contains(PlantStatus::LATE_INPUT) || s.contains(PlantStatus::SAFE_INPUT);
    let rows = log.rows();
    let late: Vec<usize> = (0..rows.len() - 1)
        .filter(|&k| off_time(rows[k].status))
        .collect();
    let diff: Vec<f64> = y_rt
        .iter()
        .zip(&y_sim)
        .map(|(a, b)| (a[0] - b[0]).abs().max((a[1] - b[1]).abs()))
        .collect();
    let first_diff = diff.iter().position(|&d| d != 0.0);
    let max_diff = diff.iter().cloned().fold(0.0, f64::max);
    println!(
        "B-mismatch {choice}: real-time vs simulate: max |dy| = {max_diff:e} m, first \
         differing sample {first_diff:?}, {} late/safe periods (first {:?}); max_e rt {} sim {}; \
         wake-up lateness p50 {} us p99 {} us p99.9 {} us max {} us; deadline misses {}",
        late.len(),
        late.first(),
        summary["max_e"],
        common::json(&sim.join("summary.json"))["max_e"],
        timing["lateness"]["p50_us"],
        timing["lateness"]["p99_us"],
        timing["lateness"]["p99_9_us"],
        timing["lateness"]["max_us"],
        timing["deadline_misses"],
    );

    // Equal to simulate, bit for bit, until the first period with an off-time input.
    match (first_diff, late.first()) {
        (None, _) => {}
        (Some(d), Some(&k)) => {
            assert!(d > k, "sample {d} differs before the first late period {k}")
        }
        (Some(d), None) => panic!("sample {d} differs from simulate with every input on time"),
    }

    // The plant alone, replaying the inputs it logged, reproduces the run bit for bit.
    let System::FiveBar { model, plant, rest } = &scenario.system else {
        panic!("B is a five-bar scenario");
    };
    let timing_grid = Timing::of(&scenario);
    let initial = fivebar_initial(model, plant, rest, &scenario.plant.initial, None).unwrap();
    let mut replay = SimulatedPlant::new(
        *plant,
        &PlantConfig::from_spec(&scenario.plant),
        PlantState {
            t: timing_grid.t0,
            q: initial.0,
            v: initial.1,
        },
    )
    .unwrap();
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(replay.state().q, row.q, "replayed state at sample {k}");
        assert_eq!(replay.state().v, row.v, "replayed velocity at sample {k}");
        if k + 1 < rows.len() {
            replay.step(&row.command.u, timing_grid.period).unwrap();
        }
    }

    // Inside the funnel (the true error), as the controller guarantees.
    // The guarantee needs the loop to run: periods with the controller's safe output (the
    // plant late past the stale limit under machine load) are outside what it covers. On the
    // free-running run it is asserted when the controller had no stale cycle (a disturbance
    // the law cannot cause); on the same two processes in lock-step (every state answered
    // before the next, a stale limit no stall reaches) it is asserted on any load.
    let controller = common::json(&rt.join("controller.json"));
    let stale = controller["stale_cycles"].as_u64().unwrap();
    let margin = summary["min_margin"].as_f64().unwrap();
    if common::load_guard("hil_run: funnel (free-running)", "stale cycles", stale, 0) {
        assert!(margin > 0.0, "error left the funnel: min margin {margin}");
    }
    let lock_step = dir.join("lock-step");
    assert!(
        common::run_launcher(
            &scenario_path,
            &lock_step,
            "hil_run_lock",
            &[
                "--controller",
                choice.name(),
                "--lock-step",
                "--stale-periods",
                "100000"
            ]
        ),
        "funnelrt run --lock-step failed (see {})",
        lock_step.display()
    );
    let locked = common::json(&lock_step.join("summary.json"));
    let locked_stale = common::json(&lock_step.join("controller.json"))["stale_cycles"].as_u64();
    assert_eq!(locked["completed"], true, "{locked}");
    assert_eq!(
        locked_stale,
        Some(0),
        "lock-step: every state answered by the law"
    );
    let locked_margin = locked["min_margin"].as_f64().unwrap();
    println!(
        "lock-step: max_e {} min margin {locked_margin}",
        locked["max_e"]
    );
    assert!(
        locked_margin > 0.0,
        "lock-step: error left the funnel: min margin {locked_margin}"
    );
}
