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
