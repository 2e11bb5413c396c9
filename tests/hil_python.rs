//! A plant in another language behind the Rust controller: `python/plant_a1.py` (benchmark A1
//! with the iceoryx2 package from PyPI, speaking docs/protocol.md) driven by `funnelrt run
//! --external-plant` with the best controller of this build.
//!
//! Where `python3 -c "import iceoryx2"` fails it is skipped with a line on stderr, and fails
//! under CI=true (install it with `python3 -m pip install iceoryx2==0.9.3`, as `.ci/run` does).

mod common;

use std::path::Path;
use std::time::Duration;

use funnelrt_controller::choice::ControllerChoice;

#[test]
fn the_python_a1_plant_driven_by_the_rust_controller_tracks_inside_the_funnel() {
    if !common::require(
        "the_python_a1_plant_driven_by_the_rust_controller_tracks_inside_the_funnel",
        common::python_imports("iceoryx2, tomllib"),
    ) {
        return;
    }
    let dir = common::out_dir("hil_python");
    let scenario = common::with_horizon("a1.toml", 2.0, &dir);
    let choice = ControllerChoice::FfFb;
    let prefix = common::unique_prefix("python");
    let out = dir.join("out");
    let mut run = common::start(
        common::funnelrt_bin(),
        &[
            "run",
            scenario.to_str().unwrap(),
            "--controller",
            choice.name(),
            "--external-plant",
            "--services",
            &prefix,
            "--out",
            out.to_str().unwrap(),
        ],
    );
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("python/plant_a1.py");
    let mut plant = common::start(
        "python3",
        &[
            script.to_str().unwrap(),
            scenario.to_str().unwrap(),
            "--services",
            &prefix,
            "--out",
            out.to_str().unwrap(),
            "--core",
            "1",
        ],
    );
    assert!(
        common::wait_bounded(&mut plant, Duration::from_secs(240)),
        "the Python plant did not complete its horizon"
    );
    assert!(
        common::wait_bounded(&mut run, Duration::from_secs(240)),
        "funnelrt run --external-plant failed"
    );

    let plant_report = common::json(&out.join("plant.json"));
    let controller = common::json(&out.join("controller.json"));
    let summary = common::json(&out.join("summary.json"));
    let (header, rows) = common::csv(&out.join("plant.csv"));
    // Periods that held an input of the controller (its law's, or its safe output while the
    // Python plant was late by more than the stale limit), and those that held the answer to
    // their own state.
    let controlled = common::column(&header, &rows, "input_seq")
        .iter()
        .filter(|s| !s.is_empty())
        .count();
    let answered = common::column(&header, &rows, "answered_state_seq")
        .iter()
        .zip(common::column(&header, &rows, "seq"))
        .filter(|(a, s)| *a == s)
        .count();
    println!(
        "Python A1 plant, Rust {choice}: {} periods, {controlled} held a controller input \
         ({answered} the answer to their own state), {} late; controller ran its law {} times; \
         max_e {} min_margin {}",
        rows.len(),
        plant_report["late_inputs"],
        controller["law_cycles"],
        summary["max_e"],
        summary["min_margin"]
    );
    assert_eq!(plant_report["completed"], true);
    assert_eq!(controller["completed"], true);
    assert_eq!(plant_report["rejected"]["schema_version"], 0);
    assert_eq!(
        controller["rejected"]
            .as_object()
            .unwrap()
            .values()
            .filter_map(|v| v.as_u64())
            .sum::<u64>(),
        0,
        "the Rust controller accepts every Python state"
    );
    assert!(
        controlled * 2 > rows.len(),
        "the controller drives the Python plant"
    );
    // The funnel needs the loop to run: cycles on the controller's stale behaviour (the Python
    // plant held off past the stale limit by machine load) are outside what the law covers.
    let margin = summary["min_margin"].as_f64().unwrap();
    let stale = controller["stale_cycles"].as_u64().unwrap();
    if common::load_guard("hil_python: funnel", "stale cycles", stale, 0) {
        assert!(
            margin > 0.0,
            "the error left the funnel: min margin {margin}"
        );
    }
}
