//! Errors are said once, in the user's terms: a scenario field out of range, a TOML value of
//! the wrong type, and iceoryx2's directory owned by another user.

mod common;

use std::process::Command;

/// `funnelrt simulate` on a copy of B-mismatch with `edit` applied; its stderr.
fn simulate_edited(test: &str, edit: impl Fn(&str) -> String) -> String {
    let dir = common::out_dir(test);
    let text = std::fs::read_to_string(common::scenario("b-mismatch.toml")).unwrap();
    let path = dir.join("edited.toml");
    std::fs::write(&path, edit(&text)).unwrap();
    let out = common::funnelrt(&["simulate", path.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    common::text(&out.stderr)
}

#[test]
fn a_field_out_of_range_is_reported_once_with_file_field_and_range() {
    let err = simulate_edited("err_rate", |t| {
        t.replace("rate_hz = 1000.0", "rate_hz = -5")
    });
    assert_eq!(
        err.matches("field `control.rate_hz` = -5: allowed 1 to 1e6 (Hz)")
            .count(),
        1,
        "{err}"
    );
    assert!(err.contains("edited.toml"), "{err}");
}

#[test]
fn a_table_where_the_model_name_belongs_says_a_string_is_expected() {
    let err = simulate_edited("err_model_table", |t| {
        t.replacen("model = \"fivebar\"\n", "", 1) + "\n[model]\nkind = \"fivebar\"\nx = 1\n"
    });
    assert!(
        err.contains("expected a string, one of `car`, `fivebar`"),
        "{err}"
    );
    assert!(!err.contains("wanted exactly 1 element"), "{err}");
}

#[test]
fn iceoryx2_directory_of_another_user_is_explained_with_the_fix() {
    // SAFETY: plain syscall.
    if unsafe { libc::geteuid() } != 0 || Command::new("runuser").arg("--help").output().is_err() {
        common::say("error_messages: not root or no runuser: the other-user case is not checked");
        assert!(std::env::var("CI").is_err(), "CI runs as root with runuser");
        return;
    }
    // As root: make sure iceoryx2's directory exists and is root's.
    let _node = funnelrt_shared::services::create_node("error_messages_root").unwrap();
    // A copy the other user can execute wherever the build lives.
    let dir = common::out_dir("err_foreign_root");
    let bin = dir.join("funnelrt");
    std::fs::copy(common::funnelrt_bin(), &bin).unwrap();
    use std::os::unix::fs::PermissionsExt as _;
    for path in [dir.parent().unwrap(), &dir] {
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(0o755)).unwrap();
    }
    let out = Command::new("runuser")
        .args(["-u", "nobody", "--"])
        .arg(&bin)
        .arg("monitor")
        .args(["--services", "funnelrt-test/nothing", "--plain"])
        .output()
        .unwrap();
    let err = common::text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(
        err.contains("cannot write it: another user ran funnelrt first")
            && err.contains("Run funnelrt as that user"),
        "{err}"
    );
}

#[test]
fn a_hybrid_spin_over_forty_percent_of_the_period_is_refused_with_its_range() {
    // 10 kHz: T = 100 µs, so at most 40 µs; refused before any port is opened.
    let scenario = common::scenario("b-mismatch-10khz.toml");
    for process in ["controller", "plant"] {
        let out = common::funnelrt(&[
            process,
            scenario.to_str().unwrap(),
            "--wait",
            "hybrid",
            "--spin-us",
            "50",
        ]);
        let err = common::text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{process}: {err}");
        assert!(
            err.contains("--spin-us 50: allowed 0 to 40 (µs, 40 % of the period 100 µs)"),
            "{process}: {err}"
        );
    }
}

#[test]
fn an_input_phase_outside_its_range_is_refused_with_its_range() {
    // Refused before any port is opened: the plant names the flag and its range.
    let scenario = common::scenario("b-mismatch.toml");
    for phase in ["0.05", "0.7"] {
        let out = common::funnelrt(&["plant", scenario.to_str().unwrap(), "--input-phase", phase]);
        let err = common::text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{phase}: {err}");
        assert!(
            err.contains(&format!("--input-phase {phase}: allowed 0.1 to 0.6")),
            "{phase}: {err}"
        );
    }
}
