//! MuJoCo's five-bar (python/fivebar_mujoco.py, the settings of docs/plants.md) against our
//! DAE plant under the same recorded feedforward u_ff on B-nominal over 3 s: the tips agree to
//! 1e-4 m and MuJoCo's soft loop closure stays closed to 1e-6 m. The figures of docs/plants.md
//! come from the same script (`python3 python/compare_mujoco.py --sweep`).

mod common;

use std::path::Path;
use std::process::Command;

#[test]
fn mujoco_and_the_dae_plant_agree_on_the_tip_under_the_same_feedforward() {
    if !common::require(
        "mujoco_and_the_dae_plant_agree_on_the_tip_under_the_same_feedforward",
        common::python_imports("mujoco, numpy"),
    ) {
        return;
    }
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let work = common::out_dir("mujoco_open_loop");
    let out = Command::new("python3")
        .arg(root.join("python/compare_mujoco.py"))
        .arg(common::scenario("b-nominal.toml"))
        .args(["--funnelrt", common::funnelrt_bin()])
        .arg("--work")
        .arg(&work)
        .output()
        .expect("python3 runs");
    assert!(out.status.success(), "{}", common::text(&out.stderr));
    let figures: serde_json::Value =
        serde_json::from_str(common::text(&out.stdout).trim()).expect("one JSON line");
    println!("{figures}");
    assert_eq!(figures["horizon_s"], 3.0);
    let tip = figures["max_tip_diff_m"].as_f64().unwrap();
    let gap = figures["max_loop_gap_m"].as_f64().unwrap();
    assert!(tip <= 1e-4, "tip difference {tip} m");
    assert!(gap <= 1e-6, "loop gap {gap} m");
    // Not a trivially small difference: the two formulations differ (MuJoCo's relative joint
    // coordinates and soft constraint), so the figure is a measurement, not zero.
    assert!(tip > 0.0);
}
