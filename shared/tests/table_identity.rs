//! The feedforward table's identity: every nominal parameter of each model changes the table's
//! model hash, so a table computed for one parameter set is refused for a scenario with
//! another, and the plant's deviations (which the feedforward does not depend on) change
//! nothing. The parameters are taken from the shipped scenario file itself, so a parameter
//! added to a model is covered without editing this test.

use std::path::{Path, PathBuf};

use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::table::{
    FeedforwardTable, GeneratorInfo, TableError, TableIdentity, TableSample,
};

fn shipped(name: &str) -> String {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    std::fs::read_to_string(path).unwrap()
}

fn parse(text: &str) -> Scenario {
    Scenario::parse(text, Path::new("identity.toml")).unwrap_or_else(|e| panic!("{e}"))
}

/// A small table with the identity `identity` and the dimensions of `scenario`'s model.
fn table_for(scenario: &Scenario, identity: TableIdentity) -> FeedforwardTable {
    let period = 0.5 * (identity.horizon[1] - identity.horizon[0]);
    fn samples<const N: usize, const M: usize>(t0: f64, period: f64) -> Vec<TableSample<N, M, 2>> {
        (0..3)
            .map(|i| TableSample {
                t: t0 + i as f64 * period,
                ..Default::default()
            })
            .collect()
    }
    let t0 = identity.horizon[0];
    let info = GeneratorInfo::default();
    match scenario.system {
        System::Car { .. } => FeedforwardTable::from_samples(
            "identity".into(),
            identity,
            period,
            info,
            &samples::<2, 1>(t0, period),
        ),
        System::FiveBar { .. } | System::Tree5 { .. } => FeedforwardTable::from_samples(
            "identity".into(),
            identity,
            period,
            info,
            &samples::<5, 2>(t0, period),
        ),
        System::Tree3 { .. } => FeedforwardTable::from_samples(
            "identity".into(),
            identity,
            period,
            info,
            &samples::<3, 2>(t0, period),
        ),
    }
}

/// `text` with the number of `section.key` moved by a few per cent (or, where it is 0, to a
/// small positive value): still a valid model.
fn perturbed(text: &str, section: &str, key: &str) -> String {
    let mut doc: toml::Table = toml::from_str(text).unwrap();
    let table = doc[section].as_table_mut().unwrap();
    let x = table[key]
        .as_float()
        .or_else(|| table[key].as_integer().map(|i| i as f64))
        .unwrap_or_else(|| panic!("{section}.{key} is a number"));
    table.insert(key.into(), toml::Value::Float(0.97 * x + 1e-3));
    toml::to_string(&doc).unwrap()
}

/// The names of the `[params]` fields of a shipped scenario: every field of its model's
/// parameter struct (they have no defaults, and unknown ones are refused).
fn parameter_names(text: &str) -> Vec<String> {
    let doc: toml::Table = toml::from_str(text).unwrap();
    doc["params"].as_table().unwrap().keys().cloned().collect()
}

fn refusal(table: &FeedforwardTable, scenario: &Scenario) -> TableError {
    let path = Path::new(env!("CARGO_TARGET_TMPDIR")).join(format!(
        "identity-{}-{}.fft",
        scenario.name,
        std::process::id()
    ));
    table.write(&path).unwrap();
    let got = FeedforwardTable::read_for_scenario(&path, scenario);
    std::fs::remove_file(&path).ok();
    got.expect_err("a table of another parameter set is refused")
}

fn every_parameter_changes_the_model_hash_and_is_refused(file: &str, count: usize) {
    let text = shipped(file);
    let nominal = parse(&text);
    let identity = TableIdentity::of_scenario(&nominal);
    let table = table_for(&nominal, identity.clone());
    let names = parameter_names(&text);
    assert_eq!(names.len(), count, "{file}: parameters {names:?}");
    for key in &names {
        let other = parse(&perturbed(&text, "params", key));
        let other_identity = TableIdentity::of_scenario(&other);
        assert_ne!(
            other_identity.model_hash, identity.model_hash,
            "{file}: params.{key} does not change the model hash"
        );
        match refusal(&table, &other) {
            TableError::Mismatch { field, .. } => {
                assert_eq!(field, "model parameter hash", "{file}: params.{key}")
            }
            e => panic!("{file}: params.{key}: refused for another reason: {e}"),
        }
    }
}

#[test]
fn every_car_parameter_changes_the_table_hash_and_a_table_of_another_set_is_refused() {
    every_parameter_changes_the_model_hash_and_is_refused("a1.toml", 6);
}

#[test]
fn every_five_bar_parameter_changes_the_table_hash_and_a_table_of_another_set_is_refused() {
    every_parameter_changes_the_model_hash_and_is_refused("b-nominal.toml", 10);
}

#[test]
fn the_five_bar_spring_rest_angle_changes_the_model_hash() {
    // delta0, the tool spring's rest angle, comes from `[rest] tool_angle`; it also moves the
    // rest output (and so the reference), but the model hash alone must already tell.
    let text = shipped("b-nominal.toml");
    let nominal = TableIdentity::of_scenario(&parse(&text));
    let other = TableIdentity::of_scenario(&parse(&perturbed(&text, "rest", "tool_angle")));
    assert_ne!(other.model_hash, nominal.model_hash);
}

#[test]
fn the_plant_deviations_do_not_change_the_table_identity() {
    // The feedforward depends on the nominal model and the reference only: B-nominal and
    // B-mismatch share one table.
    let nominal = TableIdentity::of_scenario(&parse(&shipped("b-nominal.toml")));
    let mismatch = TableIdentity::of_scenario(&parse(&shipped("b-mismatch.toml")));
    assert_eq!(nominal.model_hash, mismatch.model_hash);
    assert_eq!(nominal, mismatch);
}

#[test]
fn a_table_of_another_horizon_or_model_kind_is_refused_and_says_which() {
    let text = shipped("b-nominal.toml");
    let nominal = parse(&text);
    let mut identity = TableIdentity::of_scenario(&nominal);
    for (what, horizon) in [("start", [-0.5, 3.0]), ("end", [0.0, 3.5])] {
        identity.horizon = horizon;
        match refusal(&table_for(&nominal, identity.clone()), &nominal) {
            TableError::Mismatch { field, .. } => assert_eq!(field, "horizon", "{what}"),
            e => panic!("horizon {what}: refused for another reason: {e}"),
        }
    }
    let car = parse(&shipped("a1.toml"));
    match refusal(&table_for(&car, TableIdentity::of_scenario(&car)), &nominal) {
        TableError::Mismatch { field, .. } => assert_eq!(field, "model"),
        e => panic!("a car table on the five-bar: refused for another reason: {e}"),
    }
}
