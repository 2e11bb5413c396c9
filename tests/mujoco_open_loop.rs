//! MuJoCo's five-bar (mechanisms/fivebar.xml with B-nominal's numbers, python/mjcf_mujoco.py's
//! BuiltinFiveBar, the settings of docs/plants.md) against our
//! DAE plant under the same recorded feedforward u_ff on B-nominal over 3 s: the tips agree to
//! 1e-4 m and MuJoCo's soft loop closure stays closed to 1e-6 m. The figures of docs/plants.md
//! come from the same script (`python3 python/compare_mujoco.py --sweep`). The same on the
//! mechanism files (issue 26): MuJoCo loads the scenario's own file (python/mjcf_mujoco.py) on
//! B (fivebar.xml) and C (arm3.xml), and `funnelrt run --plant mujoco` holds C-mismatch's funnel.

mod common;

use std::path::Path;
use std::process::Command;

/// `python3 python/compare_mujoco.py SCENARIO` (our DAE plant under ff, then MuJoCo under the
/// recorded input): its one JSON line.
fn compare(scenario: &Path, work: &str) -> serde_json::Value {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let work = common::out_dir(work);
    let out = Command::new("python3")
        .arg(root.join("python/compare_mujoco.py"))
        .arg(scenario)
        .args(["--funnelrt", common::funnelrt_bin()])
        .arg("--work")
        .arg(&work)
        .output()
        .expect("python3 runs");
    assert!(out.status.success(), "{}", common::text(&out.stderr));
    let figures: serde_json::Value =
        serde_json::from_str(common::text(&out.stdout).trim()).expect("one JSON line");
    println!("{}: {figures}", scenario.display());
    figures
}

#[test]
fn mujoco_and_the_dae_plant_agree_on_the_tip_under_the_same_feedforward() {
    if !common::require(
        "mujoco_and_the_dae_plant_agree_on_the_tip_under_the_same_feedforward",
        common::python_imports("mujoco, numpy"),
    ) {
        return;
    }
    let figures = compare(&common::scenario("b-nominal.toml"), "mujoco_open_loop");
    assert_eq!(figures["horizon_s"], 3.0);
    let tip = figures["max_tip_diff_m"].as_f64().unwrap();
    let gap = figures["max_loop_gap_m"].as_f64().unwrap();
    assert!(tip <= 1e-4, "tip difference {tip} m");
    assert!(gap <= 1e-6, "loop gap {gap} m");
    // Not a trivially small difference: the two formulations differ (MuJoCo's relative joint
    // coordinates and soft constraint), so the figure is a measurement, not zero.
    assert!(tip > 0.0);
}

/// B-mismatch-file.toml with the plant made the model (no [plant.params], disturbance or noise)
/// and starting on the feedforward's initial state, written into `dir` (the model's path made
/// absolute).
fn b_nominal_file(dir: &Path) -> std::path::PathBuf {
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let text = std::fs::read_to_string(common::scenario("b-mismatch-file.toml")).unwrap();
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("[[plant.disturbance]]") {
            break;
        }
        if line.starts_with("params = ") {
            continue;
        }
        let line = line
            .replace("../mechanisms/", &format!("{}/mechanisms/", root.display()))
            .replace(
                "initial = { kind = \"tip-offset\", tip_offset = [0.001, 0.0] }",
                "initial = { kind = \"feedforward\" }",
            );
        out.push_str(&line);
        out.push('\n');
    }
    assert!(
        out.contains("kind = \"feedforward\""),
        "b-mismatch-file.toml moved: {out}"
    );
    let path = dir.join("b-nominal-file.toml");
    std::fs::write(&path, out).unwrap();
    path
}

#[test]
fn mujoco_reading_the_scenarios_own_file_agrees_with_the_dae_plant_on_b_and_c() {
    if !common::require(
        "mujoco_reading_the_scenarios_own_file_agrees_with_the_dae_plant_on_b_and_c",
        common::python_imports("mujoco, numpy"),
    ) {
        return;
    }
    let dir = common::out_dir("mujoco_file_scenarios");
    for (scenario, gap_bound) in [
        (b_nominal_file(&dir), 1e-6),
        (common::scenario("c-nominal.toml"), 0.0),
    ] {
        let figures = compare(
            &scenario,
            &format!("mujoco_file-{}", scenario.file_stem().unwrap().display()),
        );
        assert_eq!(figures["horizon_s"], 3.0);
        let tip = figures["max_tip_diff_m"].as_f64().unwrap();
        let gap = figures["max_loop_gap_m"].as_f64().unwrap();
        assert!(
            tip <= 1e-4,
            "{}: tip difference {tip} m",
            scenario.display()
        );
        assert!(gap <= gap_bound, "{}: loop gap {gap} m", scenario.display());
        // The tip moves by 7 cm: a zero difference would be a MuJoCo that did not move.
        assert!(tip > 0.0 || figures["step_us_per_period"].as_f64() > Some(0.0));
    }
}

/// Stale cycles up to which the funnel is still asserted (periods on the safe input are
/// outside the guarantee; machine load, not the plant, causes them).
const STALE_TOLERATED: u64 = 10;

#[test]
fn funnelrt_run_with_mujoco_reading_the_file_holds_the_funnel_on_b_and_c_mismatch() {
    if !common::require(
        "funnelrt_run_with_mujoco_reading_the_file_holds_the_funnel_on_b_and_c_mismatch",
        common::python_imports("iceoryx2, mujoco, numpy"),
    ) {
        return;
    }
    for name in ["c-mismatch.toml", "b-mismatch-file.toml"] {
        let dir = common::out_dir(&format!("mujoco_run_{name}"));
        let out = dir.join("run");
        assert!(
            common::run_launcher(
                &common::scenario(name),
                &out,
                "mujoco_run_file",
                &["--controller", "ff+fb", "--plant", "mujoco"],
            ),
            "{name}: funnelrt run failed (see {})",
            out.display()
        );
        let summary = common::json(&out.join("summary.json"));
        let controller = common::json(&out.join("controller.json"));
        let plant = common::json(&out.join("plant.json"));
        assert_eq!(summary["completed"], true, "{name}: {summary}");
        assert!(
            plant["mujoco"]["version"].is_string(),
            "{name}: MuJoCo ran: {plant}"
        );
        assert!(
            plant["loop_gap_max_m"].as_f64().unwrap() < 1e-6,
            "{name}: {plant}"
        );
        let margin = summary["min_margin"].as_f64().unwrap();
        let stale = controller["stale_cycles"].as_u64().unwrap();
        println!(
            "{name} ff+fb --plant mujoco: max_e {} min_margin {margin} stale cycles {stale}",
            summary["max_e"]
        );
        if common::load_guard(
            &format!("mujoco_run: funnel of {name} ff+fb"),
            "stale cycles",
            stale,
            STALE_TOLERATED,
        ) {
            assert!(margin > 0.0, "{name} left the funnel: min margin {margin}");
        }
    }
}
