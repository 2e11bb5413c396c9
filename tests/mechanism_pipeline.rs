//! The pipeline on a mechanism file (issue 26): `model = "../mechanisms/fivebar.xml"` runs
//! benchmark B-mismatch through the same feedforward, law and plant as the built-in five-bar,
//! with the same figures.

use std::path::PathBuf;
use std::time::Instant;

use funnelrt::simulate::simulate_scenario;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::{Scenario, System};

mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn out_dir(test: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("mechanism-{test}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// The built-in B-mismatch with the plant change the file scenario can express (no l2 +1 %:
/// scenarios/b-mismatch-file.toml says why).
fn builtin_without_l2() -> Scenario {
    let path = root().join("scenarios/b-mismatch.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    let changed = text.replace(
        "params = { mt = 0.48, k = 0.085, d = 0.0075, l2 = 0.2525 }",
        "params = { mt = 0.48, k = 0.085, d = 0.0075 }",
    );
    assert_ne!(
        changed, text,
        "b-mismatch.toml's plant line moved: update this test"
    );
    Scenario::parse(&changed, &path).unwrap_or_else(|e| panic!("{e}"))
}

/// |a − b| relative to |b|: "equal to 4 digits" is below 5e-5.
fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn b_mismatch_on_fivebar_xml_gives_the_builtin_max_error_and_margin_to_four_digits() {
    let start = Instant::now();
    let file = Scenario::load(root().join("scenarios/b-mismatch-file.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "b-mismatch-file.toml read and both models built in {:.3} s",
        start.elapsed().as_secs_f64()
    );
    assert!(matches!(file.system, System::Tree5 { .. }));
    let builtin = builtin_without_l2();
    for choice in [ControllerChoice::FfFb, ControllerChoice::Fb] {
        let name = choice.name();
        let ours = simulate_scenario(&file, choice, &out_dir(&format!("file-{name}")))
            .unwrap_or_else(|e| panic!("file model, {name}: {e}"));
        let theirs = simulate_scenario(&builtin, choice, &out_dir(&format!("builtin-{name}")))
            .unwrap_or_else(|e| panic!("built-in model, {name}: {e}"));
        eprintln!(
            "{name}: max |e| file {:.6e} built-in {:.6e}; margin file {:.6e} built-in {:.6e}",
            ours.max_e, theirs.max_e, ours.min_margin, theirs.min_margin
        );
        assert!(
            relative(ours.max_e, theirs.max_e) < 5e-5,
            "{name}: max |e| {} against {}",
            ours.max_e,
            theirs.max_e
        );
        assert!(
            relative(ours.min_margin, theirs.min_margin) < 5e-5,
            "{name}: margin {} against {}",
            ours.min_margin,
            theirs.min_margin
        );
        assert_eq!(ours.funnel_breaches, 0, "{name} stays in the funnel");
    }
}

#[test]
fn a_bad_plant_attribute_names_the_key_and_what_is_allowed() {
    let path = root().join("scenarios/b-mismatch-file.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    for (from, to, wanted) in [
        (
            "\"wrist.stiffness\"",
            "\"wrist.stifness\"",
            "wrist.stifness",
        ),
        (
            "\"wrist.stiffness\"",
            "\"elbow.stiffness\"",
            "no <joint> named `elbow`",
        ),
        (
            "\"tool.mass\" = 0.48",
            "\"tool.mass\" = -1.0",
            "plant.params.\"tool.mass\"",
        ),
        (
            "model = \"../mechanisms/fivebar.xml\"",
            "model = \"../mechanisms/missing.xml\"",
            "missing.xml",
        ),
    ] {
        let changed = text.replace(from, to);
        assert_ne!(changed, text);
        let e = Scenario::parse(&changed, &path).expect_err(to).to_string();
        assert!(
            e.contains("b-mismatch-file.toml") && e.contains(wanted),
            "{e}"
        );
    }
}

#[test]
fn simulate_exits_1_naming_the_scenario_the_key_and_the_mechanism_files_line() {
    let dir = common::out_dir("mechanism_bad_files");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("scenarios/b-mismatch-file.toml")).unwrap();
    let fivebar = root().join("mechanisms/fivebar.xml");
    let broken = dir.join("broken.xml");
    std::fs::write(
        &broken,
        std::fs::read_to_string(&fivebar)
            .unwrap()
            .replace("axis=\"0 0 1\" stiffness", "axis=\"0 1 0\" stiffness"),
    )
    .unwrap();
    for (name, model, from, to, wanted) in [
        (
            "key",
            fivebar.display().to_string(),
            "\"wrist.damping\"",
            "\"wrist.dampng\"",
            vec!["key.toml", "wrist.dampng", "ELEMENT.ATTRIBUTE"],
        ),
        (
            "axis",
            broken.display().to_string(),
            "",
            "",
            vec!["axis.toml", "broken.xml:", "axis"],
        ),
    ] {
        let scenario = dir.join(format!("{name}.toml"));
        let changed = text
            .replace("../mechanisms/fivebar.xml", &model)
            .replace(from, to);
        std::fs::write(&scenario, changed).unwrap();
        let out = common::funnelrt(&[
            "simulate",
            scenario.to_str().unwrap(),
            "--out",
            dir.join(name).to_str().unwrap(),
        ]);
        let stderr = common::text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {stderr}");
        for w in wanted {
            assert!(stderr.contains(w), "{name}: `{w}` not in {stderr}");
        }
    }
}

#[test]
fn c_mismatch_on_arm3_xml_leaves_the_funnel_with_ff_alone_and_holds_it_with_fb_and_ff_plus_fb() {
    let s =
        Scenario::load(root().join("scenarios/c-mismatch.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(s.system, System::Tree3 { .. }));
    let run = |choice: ControllerChoice| {
        let name = choice.name();
        let out = out_dir(&format!("c-mismatch-{name}"));
        let summary = match simulate_scenario(&s, choice, &out) {
            Ok(summary) => summary,
            Err(funnelrt::simulate::SimError::Run { summary, .. }) => *summary,
            Err(e) => panic!("{name}: {e}"),
        };
        eprintln!(
            "C-mismatch {name}: max |e| {:.7e} m, min margin {:.4}",
            summary.max_e, summary.min_margin
        );
        summary
    };
    let ff = run(ControllerChoice::Ff);
    assert!(ff.min_margin < 0.0, "ff alone leaves the funnel");
    let fb = run(ControllerChoice::Fb);
    let both = run(ControllerChoice::FfFb);
    for (name, summary) in [("fb", &fb), ("ff+fb", &both)] {
        assert!(summary.min_margin > 0.0, "{name} holds the funnel");
        assert_eq!(summary.funnel_breaches, 0, "{name}");
    }
    assert!(
        both.max_e <= fb.max_e,
        "ff+fb {} against fb {}",
        both.max_e,
        fb.max_e
    );
}
