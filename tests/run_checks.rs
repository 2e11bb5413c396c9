//! `funnelrt run` refuses a plant that cannot run behind the scenario before any setup work
//! (the feedforward solve, the processes): a replay file that is missing or not a recording of
//! the scenario's model, the Python plant (benchmark A) on a five-bar scenario, MuJoCo's
//! (benchmark B) on a car; each in words, once, naming the file. And the `--external-plant`
//! hint names the plant of the scenario's model.

mod common;

use std::time::{Duration, Instant};

/// `funnelrt run SCENARIO --out DIR ARGS..`: its exit code and stderr, and whether it wrote
/// the feedforward table (it must not have solved one).
fn run_refused(test: &str, scenario: &str, args: &[&str]) -> (Option<i32>, String, bool) {
    let dir = common::out_dir(test);
    let out = dir.join("run");
    let prefix = common::unique_prefix(test);
    let mut all = vec![
        "run",
        scenario,
        "--out",
        out.to_str().unwrap(),
        "--services",
        &prefix,
        "--no-rt",
    ];
    all.extend_from_slice(args);
    let o = common::funnelrt(&all);
    let solved = out.join("feedforward.fft").exists();
    (o.status.code(), common::text(&o.stderr), solved)
}

#[test]
fn a_missing_replay_file_is_refused_before_the_feedforward_solve() {
    let (code, err, solved) = run_refused(
        "check_replay_missing",
        "scenarios/b-mismatch.toml",
        &["--plant", "replay:/nonexistent/controller.csv"],
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(!solved, "a table was solved before the refusal: {err}");
    assert_eq!(
        err.matches("--plant replay:/nonexistent/controller.csv: cannot be read")
            .count(),
        1,
        "{err}"
    );
    assert!(!err.contains("controller.json"), "{err}");
}

#[test]
fn a_replay_file_of_another_model_is_refused_before_the_feedforward_solve() {
    // A controller.csv header of the car (one coordinate set of 2, one output): not the
    // five-bar's columns.
    let dir = common::out_dir("check_replay_columns");
    let file = dir.join("controller.csv");
    std::fs::write(
        &file,
        "cycle,state_seq,state_t_ns,mq1,mq2,mv1,mv2,my1\n0,0,0,0,0,0,0,0\n",
    )
    .unwrap();
    let replay = format!("replay:{}", file.display());
    let (code, err, solved) = run_refused(
        "check_replay_columns_run",
        "scenarios/b-mismatch.toml",
        &["--plant", &replay],
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(!solved, "{err}");
    assert!(
        err.contains("not a recording of") && err.contains("no column mq3"),
        "{err}"
    );
}

#[test]
fn the_python_plant_on_a_five_bar_scenario_is_refused_before_the_feedforward_solve() {
    let (code, err, solved) = run_refused(
        "check_python_fivebar",
        "scenarios/b-mismatch.toml",
        &["--plant", "python"],
    );
    assert_eq!(code, Some(1), "{err}");
    assert!(!solved, "{err}");
    assert_eq!(
        err.matches("--plant python is benchmark A").count(),
        1,
        "{err}"
    );
    assert!(err.contains("--plant mujoco"), "{err}");
}

#[test]
fn an_output_directory_this_user_may_not_write_is_refused_in_words() {
    // SAFETY: plain syscall.
    let root = unsafe { libc::geteuid() } == 0;
    let runuser = std::process::Command::new("runuser")
        .arg("--help")
        .output()
        .is_ok();
    if !common::require(
        "an_output_directory_this_user_may_not_write_is_refused_in_words",
        if root && runuser {
            Ok(())
        } else {
            Err("needs root and runuser, to run as another user".into())
        },
    ) {
        return;
    }
    // A copy of the binary and the scenario the other user can read, and a directory of root's
    // (0755) it may not write into.
    let dir = common::out_dir("check_out_dir_perm");
    let bin = dir.join("funnelrt");
    std::fs::copy(common::funnelrt_bin(), &bin).unwrap();
    let scenario = dir.join("b.toml");
    std::fs::copy(common::scenario("b-mismatch.toml"), &scenario).unwrap();
    let closed = dir.join("closed");
    std::fs::create_dir_all(&closed).unwrap();
    use std::os::unix::fs::PermissionsExt as _;
    for (path, mode) in [
        (dir.parent().unwrap(), 0o755),
        (dir.as_path(), 0o755),
        (closed.as_path(), 0o755),
        (scenario.as_path(), 0o644),
    ] {
        std::fs::set_permissions(path, std::fs::Permissions::from_mode(mode)).unwrap();
    }
    let out = std::process::Command::new("runuser")
        .args(["-u", "nobody", "--"])
        .arg(&bin)
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(closed.join("run"))
        .output()
        .unwrap();
    let err = common::text(&out.stderr);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert_eq!(
        err.matches("this user may not write there").count(),
        1,
        "{err}"
    );
    assert!(
        err.contains("--out DIR") && err.contains("closed/run"),
        "{err}"
    );
}

#[test]
fn the_external_plant_hint_names_the_plant_of_the_scenarios_model() {
    let dir = common::out_dir("check_external_hint");
    let prefix = common::unique_prefix("check_external_hint");
    let mut run = std::process::Command::new(common::funnelrt_bin())
        .args([
            "run",
            "scenarios/b-mismatch.toml",
            "--external-plant",
            "--no-rt",
        ])
        .args(["--services", &prefix, "--out"])
        .arg(dir.join("run"))
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // The hint comes at the start; then the run waits for a plant that never comes.
    let mut stderr = run.stderr.take().unwrap();
    let reader = std::thread::spawn(move || {
        use std::io::Read as _;
        let mut text = String::new();
        let _ = stderr.read_to_string(&mut text);
        text
    });
    let start = Instant::now();
    while start.elapsed() < Duration::from_secs(20) && run.try_wait().unwrap().is_none() {
        std::thread::sleep(Duration::from_millis(200));
        if dir.join("run").join("feedforward.fft").exists() {
            std::thread::sleep(Duration::from_millis(500));
            break;
        }
    }
    common::signal(&run, libc::SIGTERM);
    let _ = common::wait_bounded(&mut run, Duration::from_secs(60));
    let err = reader.join().unwrap();
    assert!(err.contains("python3 python/plant_mujoco.py"), "{err}");
    assert!(!err.contains("plant_a1.py"), "{err}");
}
