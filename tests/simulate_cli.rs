//! The `funnelrt simulate` command line: help, exit codes and messages.

use std::path::PathBuf;

mod common;

use common::{funnelrt, text};

fn out_dir(test: &str) -> String {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("cli-{test}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir.to_string_lossy().into_owned()
}

#[test]
fn help_explains_the_outputs_and_the_controller_choices() {
    let out = funnelrt(&["simulate", "--help"]);
    assert!(out.status.success());
    let help = text(&out.stdout);
    for word in [
        "run.csv",
        "summary.json",
        "plot.svg",
        "--controller",
        "ff+fb",
        "--out",
    ] {
        assert!(help.contains(word), "help lacks {word}:\n{help}");
    }
}

#[test]
fn a_successful_run_prints_its_summary_and_exits_with_zero() {
    let dir = out_dir("ok");
    // A run that holds the funnel (ff+fb; the default controller's may not, and then the exit
    // code is 3).
    let out = funnelrt(&[
        "simulate",
        "scenarios/a2-mismatch.toml",
        "--controller",
        "ff+fb",
        "--out",
        &dir,
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let stdout = text(&out.stdout);
    assert!(
        stdout.contains("\"max_e\"") && stdout.contains("\"A2-mismatch\""),
        "{stdout}"
    );
    assert!(PathBuf::from(&dir).join("run.csv").exists());
}

#[test]
fn a_bad_scenario_field_is_named_and_exits_non_zero() {
    let dir = PathBuf::from(out_dir("bad"));
    std::fs::create_dir_all(&dir).unwrap();
    let original = std::fs::read_to_string(
        PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml"),
    )
    .unwrap();
    let bad = original.replace("mc = 0.8", "mc = -0.8");
    assert_ne!(bad, original);
    let file = dir.join("bad.toml");
    std::fs::write(&file, bad).unwrap();
    let out = funnelrt(&[
        "simulate",
        file.to_str().unwrap(),
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = text(&out.stderr);
    assert!(
        stderr.contains("bad.toml") && stderr.contains("params.mc"),
        "{stderr}"
    );
    assert!(!dir.join("run.csv").exists(), "nothing runs on a bad file");

    let missing = funnelrt(&["simulate", "scenarios/no-such.toml"]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(text(&missing.stderr).contains("no-such.toml"));
}

#[test]
fn an_unknown_controller_is_a_usage_error() {
    let unknown = funnelrt(&["simulate", "scenarios/a1.toml", "--controller", "pid"]);
    assert_eq!(unknown.status.code(), Some(2));
    let stderr = text(&unknown.stderr);
    assert!(
        stderr.contains("pid") && stderr.contains("ff+fb"),
        "{stderr}"
    );
}
