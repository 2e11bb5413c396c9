//! `funnelrt sweep` and `funnelrt coverage` on mechanism-file scenarios (issue 26): the draws
//! change the file's attributes by element name and attribute, every draw runs, and the
//! coverage scan moves the file's own parameters.

mod common;

use common::scenario;
use funnelrt::coverage::{parameter_ranges, scenario_coverage};
use funnelrt::sweep::{SweepResult, SweepSettings, run_sweep};
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_controller::run_table::{FeedforwardOptions, table_for_run};
use funnelrt_shared::mechanism::AttributeValue;
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::sweep::RangeSet;

fn load(name: &str) -> Scenario {
    Scenario::load(scenario(name)).unwrap_or_else(|e| panic!("{e}"))
}

/// The keys of the parameters a sweep drew, in its order.
fn drawn_keys(result: &SweepResult) -> Vec<&str> {
    result
        .ranges
        .params
        .iter()
        .map(|p| p.key.as_str())
        .collect()
}

fn settings(draws: usize) -> SweepSettings {
    SweepSettings {
        draws,
        seed: 3,
        controllers: vec![ControllerChoice::FfFb, ControllerChoice::Fb],
        ranges: RangeSet::Moderate,
        threads: 1,
        progress: false,
        falsify: false,
    }
}

/// The number `key` of the plant a draw of `s` makes with `values` (key, absolute value).
fn drawn_attribute(s: &Scenario, values: &[(&str, f64)], key: &str) -> f64 {
    let spec = s.sweep.as_ref().expect("a [sweep] section");
    let system = spec.plant_system(&s.system, values).unwrap();
    let mechanism = match &system {
        System::Tree3 { plant, .. } => plant.mechanism().clone(),
        System::Tree5 { plant, .. } => plant.mechanism().clone(),
        other => panic!("not a file model: {other:?}"),
    };
    match mechanism.value(mechanism.attribute(key).unwrap()) {
        AttributeValue::Number(x) => x,
        AttributeValue::Point(p) => panic!("{key} is a point {p}"),
    }
}

#[test]
fn a_sweep_of_c_mismatch_draws_the_arms_attributes_around_the_files_values_and_runs_every_draw() {
    let s = load("c-mismatch.toml");
    let result = run_sweep(&s, &settings(4)).unwrap_or_else(|e| panic!("{e}"));
    assert!(
        result.planar,
        "the arm's tip offset is a displacement in the plane"
    );
    let keys = drawn_keys(&result);
    assert_eq!(keys, ["j3.damping", "j3.stiffness", "link3.mass"]);
    // The nominal values are the file's (arm3.xml), not the scenario's [plant.params].
    let nominal: Vec<f64> = result.ranges.params.iter().map(|p| p.nominal).collect();
    assert_eq!(nominal, [0.002, 0.05, 0.2]);
    assert_eq!(result.rows.len(), 4 * 2);
    for d in &result.draws {
        for (range, &value) in result.ranges.params.iter().zip(&d.params) {
            let r = (value / range.nominal - 1.0).abs();
            assert!(
                r <= range.relative,
                "draw {}: {} = {value}",
                d.index,
                range.key
            );
            // The drawn plant carries the drawn value under the file's name.
            let values = [(range.key.as_str(), value)];
            assert_eq!(drawn_attribute(&s, &values, &range.key), value);
        }
        assert!(d.offset[0].hypot(d.offset[1]) <= 0.0015 + 1e-15);
    }
    // The draws differ from one another (the draws are not the nominal plant every time).
    assert_ne!(result.draws[0].params, result.draws[1].params);
    for row in &result.rows {
        let o = &row.outcome;
        assert!(
            o.completed && o.stats.max_e.is_finite() && o.stats.max_e > 0.0,
            "draw {} {}: {o:?}",
            row.draw,
            row.controller
        );
    }
    // Moderate draws around C-mismatch stay in the funnel with the funnel law (as the
    // scenario itself does with fb and ff+fb).
    for row in &result.rows {
        assert!(
            row.outcome.held,
            "draw {} {} left the funnel: {:?}",
            row.draw, row.controller, row.outcome
        );
    }
}

#[test]
fn a_sweep_of_b_mismatch_file_runs_on_the_five_bars_file_with_its_attributes_drawn() {
    let s = load("b-mismatch-file.toml");
    let result = run_sweep(&s, &settings(2)).unwrap_or_else(|e| panic!("{e}"));
    let keys = drawn_keys(&result);
    assert_eq!(keys, ["tool.mass", "wrist.damping", "wrist.stiffness"]);
    assert_eq!(result.rows.len(), 2 * 2);
    assert!(
        result
            .rows
            .iter()
            .all(|r| r.outcome.completed && r.outcome.held)
    );
}

#[test]
fn a_sweep_range_on_a_name_the_file_does_not_have_is_refused_naming_the_files_parameters() {
    let path = scenario("c-mismatch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let bad = text.replace("\"j3.damping\" = 0.50", "\"j9.damping\" = 0.50");
    assert_ne!(
        bad, text,
        "c-mismatch.toml's [sweep] line moved: update this test"
    );
    let error = Scenario::parse(&bad, &path).unwrap_err().to_string();
    assert!(
        error.contains("j9.damping") && error.contains("j3.stiffness"),
        "{error}"
    );
}

#[test]
fn the_coverage_scan_of_c_mismatch_moves_each_of_the_files_parameters_alone() {
    let s = load("c-mismatch.toml");
    let table = table_for_run(&s, &FeedforwardOptions::default()).unwrap();
    let plant = scenario_coverage(&s, &table)
        .unwrap()
        .expect("a non-minimum-phase law");
    assert!(plant.worst_zero.is_finite());
    let limit = 0.5;
    let ranges = parameter_ranges(&s, &table, limit)
        .unwrap()
        .expect("a non-minimum-phase law");
    let System::Tree3 { model, .. } = &s.system else {
        panic!("arm3.xml is a three-joint file")
    };
    let names: Vec<&str> = ranges.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(names, model.mechanism().scanned_keys());
    assert!(names.contains(&"link2.pos") && names.contains(&"j3.stiffness"));
    for r in &ranges {
        assert!(
            (0.0..=limit).contains(&r.decrease) && (0.0..=limit).contains(&r.increase),
            "{r:?}"
        );
    }
    eprintln!("{ranges:?}");
}
