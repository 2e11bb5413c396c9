//! Scenario files: the shipped ones load, and bad input is refused with a message that names the
//! file, the field and what is allowed.

use std::path::{Path, PathBuf};

use funnelrt_shared::scenario::{InitialState, Scenario, System};

fn dir() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios")
}

#[test]
fn every_shipped_scenario_loads() {
    for name in ["a1", "a2", "a2-mismatch", "b-nominal", "b-mismatch"] {
        let s =
            Scenario::load(dir().join(format!("{name}.toml"))).unwrap_or_else(|e| panic!("{e}"));
        assert_eq!(s.name.to_lowercase(), name);
    }
}

#[test]
fn mismatch_scenarios_perturb_only_the_plant() {
    let s = Scenario::load(dir().join("b-mismatch.toml")).unwrap();
    let System::FiveBar { model, plant, .. } = s.system else {
        panic!("five-bar")
    };
    assert_eq!(model.params.mt, 0.4);
    assert_eq!(plant.params.mt, 0.48);
    assert_eq!(plant.params.l2, 0.2525);
    assert_eq!(plant.params.l1, model.params.l1);
    assert_eq!(
        plant.delta0, model.delta0,
        "delta0 is a property of the joint"
    );
    assert_eq!(
        s.plant.initial,
        InitialState::TipOffset {
            tip_offset: [0.001, 0.0]
        }
    );
    assert_eq!(s.plant.disturbances.len(), 1);
}

fn error_of(text: &str) -> String {
    Scenario::parse(text, Path::new("scenarios/broken.toml"))
        .unwrap_err()
        .to_string()
}

fn a1_with(from: &str, to: &str) -> String {
    let text = std::fs::read_to_string(dir().join("a1.toml")).unwrap();
    assert!(text.contains(from), "fixture line {from}");
    text.replacen(from, to, 1)
}

#[test]
fn a_negative_mass_names_the_file_the_field_and_the_range() {
    let msg = error_of(&a1_with("m1 = 4.0", "m1 = -4.0"));
    assert!(
        msg.contains("scenarios/broken.toml") && msg.contains("params.m1") && msg.contains("> 0"),
        "{msg}"
    );
}

#[test]
fn an_unknown_field_is_refused_with_its_name() {
    let msg = error_of(&a1_with("m1 = 4.0", "m1 = 4.0\nmass = 3.0"));
    assert!(msg.contains("broken.toml") && msg.contains("mass"), "{msg}");
}

#[test]
fn a_plant_override_of_a_missing_parameter_is_refused() {
    let msg = error_of(&a1_with(
        "initial = { kind = \"rest\" }",
        "params = { mtool = 1.0 }\ninitial = { kind = \"rest\" }",
    ));
    assert!(
        msg.contains("plant.params.mtool") && msg.contains("allowed"),
        "{msg}"
    );
}

#[test]
fn a_funnel_that_widens_and_a_bad_rate_are_refused() {
    let msg = error_of(&a1_with("eps0 = 5.1", "eps0 = 0.05"));
    assert!(
        msg.contains("funnel.eps0") && msg.contains(">= eps_inf"),
        "{msg}"
    );
    let msg = error_of(&a1_with("rate_hz = 1000.0", "rate_hz = 0.0"));
    assert!(
        msg.contains("control.rate_hz") && msg.contains("1 to 1e6"),
        "{msg}"
    );
}

#[test]
fn an_unreachable_rest_point_is_refused() {
    let text = std::fs::read_to_string(dir().join("b-nominal.toml")).unwrap();
    let msg = error_of(&text.replace("end_point = [0.0, 0.33]", "end_point = [0.0, 0.9]"));
    assert!(msg.contains("rest.end_point"), "{msg}");
}

#[test]
fn a_missing_file_is_named() {
    let msg = Scenario::load("scenarios/nope.toml")
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("scenarios/nope.toml") && msg.contains("cannot read"),
        "{msg}"
    );
}

#[test]
fn a_zero_lqr_input_weight_names_the_file_the_field_and_the_range() {
    let msg = error_of(&a1_with(
        "[control]",
        "[control.lqr]\ninput_weight = 0.0\n\n[control]",
    ));
    // TOML puts a `[control.lqr]` table before `[control]` into the same `control` table.
    assert!(
        msg.contains("broken.toml")
            && msg.contains("control.lqr.input_weight")
            && msg.contains("> 0"),
        "{msg}"
    );
    let msg = error_of(&a1_with(
        "[control]",
        "[control.lqr]\nintegral_weight = -1.0\n\n[control]",
    ));
    assert!(
        msg.contains("control.lqr.integral_weight") && msg.contains(">= 0"),
        "{msg}"
    );
}

#[test]
fn bad_noise_delay_and_input_limit_values_name_the_file_the_field_and_the_range() {
    let cases = [
        ("[plant.noise]\nv_std = -1e-4", "plant.noise.v_std", ">= 0"),
        ("delay_samples = 101", "plant.delay_samples", "0 to 100"),
        ("input_limit = 0.0", "plant.input_limit", "> 0"),
    ];
    for (line, field, range) in cases {
        let text = if line.starts_with('[') {
            a1_with(
                "initial = { kind = \"rest\" }",
                &format!("initial = {{ kind = \"rest\" }}\n{line}"),
            )
        } else {
            a1_with(
                "initial = { kind = \"rest\" }",
                &format!("{line}\ninitial = {{ kind = \"rest\" }}"),
            )
        };
        let msg = error_of(&text);
        assert!(
            msg.contains("broken.toml") && msg.contains(field) && msg.contains(range),
            "{field}: {msg}"
        );
    }
    let ok = a1_with(
        "initial = { kind = \"rest\" }",
        "delay_samples = 1\ninput_limit = 0.05\ninitial = { kind = \"rest\" }",
    );
    let s = Scenario::parse(&ok, Path::new("scenarios/ok.toml")).unwrap();
    assert_eq!(
        (s.plant.delay_samples, s.plant.input_limit),
        (1, Some(0.05))
    );
}

#[test]
fn a_scenario_without_a_plant_section_loads_with_the_plant_defaults() {
    // `[plant]` is optional (scenarios/README.md): the nominal plant from rest, 1 substep.
    let text = std::fs::read_to_string(dir().join("a1.toml")).unwrap();
    let cut = text
        .find("\n[plant]")
        .expect("a1.toml has a [plant] section");
    let s =
        Scenario::parse(&text[..cut], Path::new("no-plant.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(s.plant.substeps, 1);
    assert_eq!(s.plant.delay_samples, 0);
    assert_eq!(s.plant.initial, InitialState::Rest);
    assert!(s.plant.disturbances.is_empty() && s.plant.input_limit.is_none());
}
