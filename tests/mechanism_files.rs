//! The planar MJCF files of `mechanisms/` (issue 26, `docs/mechanisms.md`) read by
//! `funnelrt_shared::mjcf`: the five-bar file reproduces the hand-written benchmark B model's
//! kinematics (tip and loop closure at random assembled configurations), the arm's tip is the
//! rods' closed form, MuJoCo reads the same files to the same tip, and bad files are refused
//! with the line, the column and what is allowed.

mod common;

use std::path::{Path, PathBuf};

use funnelrt_shared::mechanism::Mechanism;
use funnelrt_shared::mjcf::{self, MjcfError};
use funnelrt_shared::model::Vector;
use funnelrt_shared::model::fivebar::{self, FiveBar, idx};
use funnelrt_shared::scenario::{Scenario, System};
use glam::DVec2;

fn mechanism(name: &str) -> Mechanism {
    let path = mechanism_path(name);
    mjcf::read(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn mechanism_path(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("mechanisms")
        .join(name)
}

fn builtin_fivebar() -> (FiveBar, Vector<{ fivebar::N }>) {
    let scenario = Scenario::load(common::scenario("b-nominal.toml")).unwrap();
    let System::FiveBar { model, rest, .. } = scenario.system else {
        panic!("b-nominal is a five-bar scenario");
    };
    (model, rest)
}

/// The file's coordinates (joint angles from the drawn pose, in tree order: θ1, φ1 − θ1, θ2,
/// φ2 − θ2, ψ − φ2) of the built-in model's absolute angles `q`, the file drawn at `rest`.
fn file_coordinates(q: &Vector<{ fivebar::N }>, rest: &Vector<{ fivebar::N }>) -> Vec<f64> {
    use idx::*;
    let relative = |q: &Vector<{ fivebar::N }>| {
        [
            q[THETA1],
            q[PHI1] - q[THETA1],
            q[THETA2],
            q[PHI2] - q[THETA2],
            q[PSI] - q[PHI2],
        ]
    };
    let (now, drawn) = (relative(q), relative(rest));
    now.iter().zip(drawn.iter()).map(|(a, b)| a - b).collect()
}

/// A small deterministic generator (xorshift), so that the draws are the same on every run.
struct Draws(u64);

impl Draws {
    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        lo + (hi - lo) * (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[test]
fn the_fivebar_file_has_the_builtin_models_tip_and_closure_at_1000_assembled_configurations() {
    let file = mechanism("fivebar.xml");
    assert_eq!(file.coordinates(), fivebar::N);
    assert_eq!(file.constraints(), fivebar::L);
    assert_eq!(file.motors.len(), fivebar::M);
    let (model, rest) = builtin_fivebar();
    let p0 = model.end_point(&rest);
    let mut draws = Draws(0x5eed_f17e_ba5e_0001);
    let (mut worst_tip, mut worst_closure) = (0.0f64, 0.0f64);
    let mut tried = 0;
    while tried < 1000 {
        let p = p0 + DVec2::new(draws.uniform(-0.08, 0.08), draws.uniform(-0.06, 0.06));
        let Some(q) = model.assemble(p, draws.uniform(0.5, 2.6)) else {
            continue;
        };
        tried += 1;
        let s = file_coordinates(&q, &rest);
        worst_tip = worst_tip.max((file.site_position(&s) - model.tip(&q)).length());
        worst_closure = worst_closure.max(file.closure(&s)[0].length());
    }
    println!(
        "fivebar.xml against the built-in model, 1000 configurations: tip {worst_tip:.2e} m, closure {worst_closure:.2e} m"
    );
    assert!(worst_tip < 1e-12, "tip differs by {worst_tip:e} m");
    assert!(worst_closure < 1e-12, "loop residual {worst_closure:e} m");
    // The motors drive the cranks, the spring is the tool's: as in the built-in model.
    assert_eq!(file.joints[file.motors[0].joint].name, "theta1");
    assert_eq!(file.joints[file.motors[1].joint].name, "theta2");
    let wrist = &file.joints[4];
    assert_eq!(
        (wrist.stiffness, wrist.damping),
        (model.params.k, model.params.d)
    );
    // A configuration the loop does not close at is seen as such.
    let mut open = file_coordinates(&rest, &rest);
    open[0] += 0.01;
    assert!(file.closure(&open)[0].length() > 1e-3);
}

#[test]
fn the_arm_files_tip_is_the_closed_form_of_its_three_rods() {
    let arm = mechanism("arm3.xml");
    assert_eq!(
        (arm.coordinates(), arm.constraints(), arm.motors.len()),
        (3, 0, 2)
    );
    let q = [0.3, 1.2, 0.0];
    let (a1, a2, a3) = (q[0], q[0] + q[1], q[0] + q[1] + q[2]);
    let closed =
        0.30 * DVec2::from_angle(a1) + 0.30 * DVec2::from_angle(a2) + 0.15 * DVec2::from_angle(a3);
    let tip = arm.site_position(&q);
    assert!((tip - closed).length() < 1e-15, "{tip} against {closed}");
    let j3 = &arm.joints[2];
    assert_eq!((j3.stiffness, j3.springref, j3.damping), (0.05, 0.0, 0.002));
    let inertia: Vec<f64> = arm.bodies.iter().map(|b| b.inertia).collect();
    let rods = [1.0 * 0.09 / 12.0, 0.8 * 0.09 / 12.0, 0.2 * 0.0225 / 12.0];
    for (i, r) in inertia.iter().zip(rods) {
        assert!((i - r).abs() < 1e-15);
    }
}

#[test]
fn mujoco_reads_the_same_files_to_the_same_tip() {
    if !common::require(
        "mechanism_files: MuJoCo reads the mechanism files",
        common::python_imports("mujoco"),
    ) {
        return;
    }
    let (model, rest) = builtin_fivebar();
    let p = model.end_point(&rest) + DVec2::new(0.03, -0.02);
    let q_fivebar = file_coordinates(&model.assemble(p, 1.2).unwrap(), &rest);
    for (name, q) in [
        ("fivebar.xml", q_fivebar),
        ("arm3.xml", vec![0.3, 1.2, -0.4]),
    ] {
        let ours = mechanism(name).site_position(&q);
        let script = format!(
            "import mujoco\nm = mujoco.MjModel.from_xml_path({path:?})\nd = mujoco.MjData(m)\n\
             d.qpos[:] = {q:?}\nmujoco.mj_kinematics(m, d)\nprint(repr(float(d.site_xpos[0][0])), repr(float(d.site_xpos[0][1])), m.nq, m.nu, m.neq)",
            path = mechanism_path(name).display().to_string(),
        );
        let out = std::process::Command::new("python3")
            .args(["-c", &script])
            .output()
            .unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        let text = String::from_utf8(out.stdout).unwrap();
        let fields: Vec<&str> = text.split_whitespace().collect();
        let theirs = DVec2::new(fields[0].parse().unwrap(), fields[1].parse().unwrap());
        println!(
            "{name}: tip ours {ours}, MuJoCo {theirs}, nq/nu/neq {}",
            fields[2..].join("/")
        );
        assert!(
            (ours - theirs).length() < 1e-12,
            "{name}: {ours} against MuJoCo's {theirs}"
        );
        assert_eq!(fields[2].parse::<usize>().unwrap(), q.len());
    }
}

fn refused(text: &str) -> MjcfError {
    match mjcf::parse(text, "bad.xml") {
        Ok(_) => panic!("accepted:\n{text}"),
        Err(e) => e,
    }
}

const ARM_HEAD: &str = "<mujoco model=\"t\">\n<compiler angle=\"radian\"/>\n<worldbody>\n";
const BODY: &str = "<body name=\"b\" pos=\"0 0 0\">\n<joint name=\"j\" axis=\"0 0 1\"/>\n\
    <inertial pos=\"0.1 0 0\" mass=\"1\" diaginertia=\"1e-9 0.01 0.01\"/>\n";
const ARM_TAIL: &str =
    "</body>\n</worldbody>\n<actuator><motor joint=\"j\"/></actuator>\n</mujoco>\n";

fn arm(inside: &str) -> String {
    format!("{ARM_HEAD}{BODY}{inside}{ARM_TAIL}")
}

#[test]
fn bad_files_are_refused_with_the_line_column_and_what_is_allowed() {
    // The reference file is read, so that each case below fails for its own reason.
    mjcf::parse(&arm("<site name=\"tip\" pos=\"0.2 0 0\"/>\n"), "good.xml").unwrap();
    let e = refused("<mujoco>\n<worldbody>\n<body name=\"b\">\n</mujoco>\n");
    assert!(e.message.contains("not well-formed") && e.line == 4, "{e}");
    let e = refused(&arm("<site name=\"tip\"/>\n<geom type=\"box\"/>\n"));
    assert!(
        e.message.contains("<geom>") && e.message.contains("supported:") && e.line == 8,
        "{e}"
    );
    let e = refused(&arm(
        "<site name=\"tip\" pos=\"0 0 0\" quat=\"1 0 0 0\"/>\n",
    ));
    assert!(
        e.message.contains("`quat`") && e.message.contains("name, pos"),
        "{e}"
    );
    let e = refused(&arm("<site name=\"tip\"/>\n").replace("axis=\"0 0 1\"", "axis=\"1 0 0\""));
    assert!(e.message.contains("not along z") && e.line == 5, "{e}");
    let e = refused(&arm(""));
    assert!(e.message.contains("no <site>"), "{e}");
    let e = refused(
        &arm("<site name=\"tip\"/>\n").replace("<actuator><motor joint=\"j\"/></actuator>", ""),
    );
    assert!(e.message.contains("no <actuator><motor>"), "{e}");
    let e =
        refused(&arm("<site name=\"tip\"/>\n").replace("motor joint=\"j\"", "motor joint=\"k\""));
    assert!(e.message.contains("\"k\""), "{e}");
    let e = refused(&arm("<site name=\"tip\"/>\n").replace(" mass=\"1\"", " mass=\"-1\""));
    assert!(
        e.message.contains("mass") && e.message.contains("> 0"),
        "{e}"
    );
    let e = refused(&arm("<site name=\"tip\" pos=\"0.2 0 0.1\"/>\n"));
    assert!(e.message.contains("z = 0.1"), "{e}");
    let e = refused(&arm("<site name=\"tip\"/>\n").replace(
        "<inertial pos=\"0.1 0 0\" mass=\"1\" diaginertia=\"1e-9 0.01 0.01\"/>\n",
        "",
    ));
    assert!(e.message.contains("no <inertial>"), "{e}");
    let e = refused(&arm("<site name=\"tip\"/>\n").replace("axis=\"0 0 1\"", "type=\"ball\""));
    assert!(
        e.message.contains("\"ball\"") && e.message.contains("hinge"),
        "{e}"
    );
    let e = refused(&arm("<site name=\"tip\"/>\n").replace(
        "<actuator><motor joint=\"j\"/></actuator>",
        "<actuator><motor joint=\"j\"/></actuator><equality><motor joint=\"j\"/></equality>",
    ));
    assert!(
        e.message.contains("<motor> in <equality>") && e.message.contains("connect"),
        "{e}"
    );
    // Every message names the file.
    assert!(e.to_string().starts_with("bad.xml:"), "{e}");
}
