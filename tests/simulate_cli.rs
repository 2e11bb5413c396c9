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

/// `simulate` and `run` default to the same controller (issue 28: `simulate` defaulted to
/// `none`, `run` to ff+fb); that `simulate` runs it without `--controller` is checked by
/// [`with_json_stdout_is_the_summary_json_and_nothing_else`].
#[test]
fn simulate_and_run_default_to_the_same_controller() {
    let default_of = |command: &str| {
        let help = text(&funnelrt(&[command, "--help"]).stdout);
        let entry = help
            .split("--controller")
            .nth(1)
            .and_then(|rest| rest.split("\n      --").next())
            .unwrap_or_else(|| panic!("{command} --help has no --controller:\n{help}"))
            .to_owned();
        entry
            .split("[default: ")
            .nth(1)
            .and_then(|d| d.split(']').next())
            .unwrap_or_else(|| panic!("{command} --controller names no default:\n{entry}"))
            .to_owned()
    };
    assert_eq!(default_of("simulate"), "ff+fb");
    assert_eq!(default_of("run"), "ff+fb");
}

#[test]
fn a_successful_run_prints_its_summary_in_words_and_exits_with_zero() {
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
    // The default controller is ff+fb, as for `run`; it holds the funnel on A2-mismatch.
    assert!(
        stdout.starts_with("A2-mismatch, ff+fb at 1000 Hz: held the funnel"),
        "{stdout}"
    );
    for word in ["max |e|", "min margin", "funnel breaches", "wrote "] {
        assert!(stdout.contains(word), "summary lacks {word}: {stdout}");
    }
    assert!(PathBuf::from(&dir).join("run.csv").exists());
}

#[test]
fn with_json_stdout_is_the_summary_json_and_nothing_else() {
    let dir = out_dir("json");
    let out = funnelrt(&[
        "simulate",
        "scenarios/a2-mismatch.toml",
        "--json",
        "--out",
        &dir,
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let printed: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("stdout is not JSON ({e}): {}", text(&out.stdout)));
    let written = common::json(&PathBuf::from(&dir).join("summary.json"));
    assert_eq!(printed, written, "stdout is summary.json");
    assert_eq!(printed["controller"], "ff+fb");
    assert_eq!(printed["scenario"], "A2-mismatch");
    assert!(
        printed["max_e"]
            .as_f64()
            .is_some_and(|e| e > 0.0 && e.is_finite())
    );
    assert!(
        text(&out.stderr).contains("wrote "),
        "{}",
        text(&out.stderr)
    );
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
