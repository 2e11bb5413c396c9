//! `funnelrt run` needs no binary but itself. On a fresh machine the README's `cargo run
//! --release` builds only the `funnelrt` binary, not `funnelrt-controller` and `funnelrt-plant`;
//! the launcher therefore starts both processes as its own `controller` and `plant`
//! subcommands. Checked by running a copy of the launcher from a directory that holds nothing
//! else.

mod common;

#[test]
fn the_launcher_alone_runs_both_processes_and_leaves_their_recordings() {
    let dir = common::out_dir("launcher_alone");
    let launcher = dir.join("funnelrt");
    std::fs::copy(common::funnelrt_bin(), &launcher).expect("copy the launcher");
    let scenario = common::with_horizon("b-mismatch.toml", 0.5, &dir);
    let out = dir.join("out");
    assert!(
        common::run_launcher_with(launcher.to_str().unwrap(), &scenario, &out, "launcher", &[]),
        "`funnelrt run` from a directory without the process binaries failed"
    );
    for file in [
        "controller.csv",
        "controller.json",
        "plant.csv",
        "plant.json",
    ] {
        assert!(
            out.join(file).is_file(),
            "{file} missing in {}",
            out.display()
        );
    }
    let controller = common::json(&out.join("controller.json"));
    assert_eq!(controller["completed"], true, "{controller}");
}

#[test]
fn run_with_the_mujoco_plant_and_no_python_says_what_to_install() {
    let dir = common::out_dir("launcher_no_python");
    let scenario = common::with_horizon("b-mismatch.toml", 0.2, &dir);
    let prefix = common::unique_prefix("no_python");
    let out = std::process::Command::new(common::funnelrt_bin())
        .args(["run", scenario.to_str().unwrap(), "--plant", "mujoco"])
        .arg("--out")
        .arg(dir.join("out"))
        .args(["--services", &prefix])
        .env("FUNNELRT_PYTHON", dir.join("no-such-python3"))
        .output()
        .expect("the launcher runs");
    let stderr = common::text(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("no-such-python3") && stderr.contains("pip install mujoco iceoryx2==0.9.3"),
        "{stderr}"
    );
}
