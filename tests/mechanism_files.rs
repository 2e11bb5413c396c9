//! The planar MJCF files of `mechanisms/` (issue 26, `docs/mechanisms.md`) read by
//! `funnelrt_shared::mjcf`: the five-bar file reproduces the hand-written benchmark B model's
//! kinematics (tip and loop closure at random assembled configurations), the arm's tip is the
//! rods' closed form, MuJoCo reads the same files to the same tip, and bad files are refused
//! with the line, the column and what is allowed.

mod common;

use std::path::{Path, PathBuf};

use funnelrt_shared::alloc_count::{CountingAllocator, allocations};
use funnelrt_shared::mechanism::Mechanism;
use funnelrt_shared::mjcf::{self, MjcfError};
use funnelrt_shared::model::Vector;
use funnelrt_shared::model::fivebar::{self, FiveBar, idx};
use funnelrt_shared::scenario::{Scenario, System};
use glam::DVec2;

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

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
             d.qpos[:] = {q:?}\nmujoco.mj_kinematics(m, d)\ntip = d.site({site:?}).xpos\nprint(repr(float(tip[0])), repr(float(tip[1])), m.nq, m.nu, m.neq)",
            path = mechanism_path(name).display().to_string(),
            site = mechanism(name).site.name,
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

/// fivebar.xml closes its loop by two sites (`<connect site1 site2>`, MuJoCo's site
/// connection): the sites are the anchors, the third site the output, a site's `pos` changed by
/// name moves its anchor (a plant with longer links), and a wrong site connection is refused.
#[test]
fn a_site_connection_takes_its_anchors_from_the_sites_and_moves_with_them() {
    use funnelrt_shared::mechanism::AttributeValue;
    let mut five = mechanism("fivebar.xml");
    assert_eq!(five.site.name, "tip");
    let names: Vec<&str> = five.anchor_sites.iter().map(|s| s.name.as_str()).collect();
    assert_eq!(names, ["end1", "end2"]);
    let c = five.connects[0];
    assert_eq!(
        (c.anchor1, c.anchor2),
        (DVec2::new(0.25, 0.0), DVec2::new(0.25, 0.0))
    );
    let drawn = vec![0.0; 5];
    assert!(five.closure(&drawn)[0].length() < 1e-15);
    let end1 = five.attribute("end1.pos").unwrap();
    five.set(
        end1,
        AttributeValue::Point(DVec2::new(0.2525, 0.0)),
        "end1.pos",
    )
    .unwrap();
    assert_eq!(five.connects[0].anchor1, DVec2::new(0.2525, 0.0));
    // The drawn pose no longer closes: the first link's end moved 2.5 mm along it.
    let gap = five.closure(&drawn)[0].length();
    assert!((gap - 0.0025).abs() < 1e-12, "gap {gap}");
    let text = std::fs::read_to_string(mechanism_path("fivebar.xml")).unwrap();
    let connect = "site1=\"end1\" site2=\"end2\"";
    assert!(
        text.contains(connect),
        "fivebar.xml's connect changed: update this test"
    );
    let e = refused(&text.replace(connect, "site1=\"end1\" site2=\"end2\" anchor=\"0 0 0\""));
    assert!(
        e.message.contains("takes no `anchor`") && e.message.contains("site1 and site2"),
        "{e}"
    );
    let e = refused(&text.replace(connect, "site1=\"end1\" site2=\"nope\""));
    assert!(e.message.contains("site \"nope\""), "{e}");
    let e = refused(&text.replace(connect, "site1=\"end1\""));
    assert!(e.message.contains("needs `site2`"), "{e}");
    let e = refused(&text.replace("<site name=\"tip\" pos=\"0.15 0 0\"/>", ""));
    assert!(e.message.contains("no <site> for the output"), "{e}");
}

/// ‖a − b‖ / max(‖b‖, 1): the relative difference of two quantities, absolute near zero.
fn relative(a: f64, b: f64) -> f64 {
    a / b.max(1.0)
}

#[test]
fn the_model_built_from_fivebar_xml_is_the_builtin_model_in_relative_coordinates() {
    use funnelrt_shared::model::tree::TreeModel;
    use funnelrt_shared::model::{Matrix, Model};
    const N: usize = fivebar::N;
    let file =
        TreeModel::<N, { fivebar::L }, { fivebar::M }>::new(&mechanism("fivebar.xml")).unwrap();
    let (model, rest) = builtin_fivebar();
    // q = rest + T s: the file's coordinates s (θ1, φ1 − θ1, θ2, φ2 − θ2, ψ − φ2 from the drawn
    // pose) against the built-in absolute angles q = (θ1, θ2, φ1, φ2, ψ).
    #[rustfmt::skip]
    let t = Matrix::<N, N>::from_row_slice(&[
        1.0, 0.0, 0.0, 0.0, 0.0, // θ1 = s0
        0.0, 0.0, 1.0, 0.0, 0.0, // θ2 = s2
        1.0, 1.0, 0.0, 0.0, 0.0, // φ1 = s0 + s1
        0.0, 0.0, 1.0, 1.0, 0.0, // φ2 = s2 + s3
        0.0, 0.0, 1.0, 1.0, 1.0, // ψ = s2 + s3 + s4
    ]);
    let mut draws = Draws(0x0dd_ba11_cafe_f00d);
    let mut worst = [0.0f64; 12];
    let names = [
        "M",
        "f",
        "g",
        "G",
        "G curvature",
        "B",
        "h",
        "H",
        "h curvature",
        "energy",
        "Ṁ[v] v",
        "ṗ (momentum rate derivative)",
    ];
    for _ in 0..1000 {
        let s = Vector::<N>::from_fn(|_, _| draws.uniform(-0.4, 0.4));
        let ds = Vector::<N>::from_fn(|_, _| draws.uniform(-3.0, 3.0));
        let dds = Vector::<N>::from_fn(|_, _| draws.uniform(-30.0, 30.0));
        let (q, v) = (rest + t * s, t * ds);
        let mut ours = funnelrt_shared::model::dynamics::StateTerms::<N, 2, 2>::zeros();
        let mut theirs = ours;
        file.state_terms(&s, &ds, &mut ours);
        model.state_terms(&q, &v, &mut theirs);
        let (mut g1, mut g2) = (Vector::<2>::zeros(), Vector::<2>::zeros());
        file.constraints(&s, &mut g1);
        model.constraints(&q, &mut g2);
        let (mut h1, mut h2) = (Vector::<2>::zeros(), Vector::<2>::zeros());
        file.output(&s, &mut h1);
        model.output(&q, &mut h2);
        let pairs = [
            (
                (ours.mass - t.transpose() * theirs.mass * t).norm(),
                (t.transpose() * theirs.mass * t).norm(),
            ),
            (
                (ours.forces - t.transpose() * theirs.forces).norm(),
                theirs.forces.norm(),
            ),
            ((g1 - g2).norm(), g2.norm()),
            (
                (ours.constraint_jacobian - theirs.constraint_jacobian * t).norm(),
                theirs.constraint_jacobian.norm(),
            ),
            (
                (ours.constraint_curvature - theirs.constraint_curvature).norm(),
                theirs.constraint_curvature.norm(),
            ),
            (
                (ours.input - t.transpose() * theirs.input).norm(),
                theirs.input.norm(),
            ),
            ((h1 - h2).norm(), h2.norm()),
            (
                (ours.output_jacobian - theirs.output_jacobian * t).norm(),
                theirs.output_jacobian.norm(),
            ),
            (
                (ours.output_curvature - theirs.output_curvature).norm(),
                theirs.output_curvature.norm(),
            ),
        ];
        for (w, (d, scale)) in worst.iter_mut().zip(pairs) {
            *w = w.max(relative(d, scale));
        }
        let rate = t.transpose() * theirs.mass_rate_times_v;
        worst[10] = worst[10].max(relative(
            (ours.mass_rate_times_v - rate).norm(),
            rate.norm(),
        ));
        let (mut ours_rate, mut builtin_rate) = (Vector::<N>::zeros(), Vector::<N>::zeros());
        file.free_momentum_rate_derivative(&s, &ds, &dds, &mut ours_rate);
        model.free_momentum_rate_derivative(&q, &v, &(t * dds), &mut builtin_rate);
        let rate = t.transpose() * builtin_rate;
        worst[11] = worst[11].max(relative((ours_rate - rate).norm(), rate.norm()));
        let energy = model.energy(&q, &v);
        worst[9] = worst[9].max(relative(
            (file.energy(&s, &ds) - energy).abs(),
            energy.abs(),
        ));
    }
    for (name, w) in names.iter().zip(worst) {
        println!("fivebar.xml model against the built-in, 1000 states: {name} {w:.2e}");
    }
    for (name, w) in names.iter().zip(worst) {
        assert!(w < 1e-12, "{name} differs by {w:e} (relative)");
    }
}

#[test]
fn the_file_built_model_evaluates_without_allocating() {
    use funnelrt_shared::model::tree::TreeModel;
    use funnelrt_shared::model::{Matrix, Model};
    let file = TreeModel::<5, 2, 2>::new(&mechanism("fivebar.xml")).unwrap();
    let mut terms = funnelrt_shared::model::dynamics::StateTerms::<5, 2, 2>::zeros();
    let (mut g, mut y) = (Vector::<2>::zeros(), Vector::<2>::zeros());
    let mut b = Matrix::<5, 2>::zeros();
    let q = Vector::<5>::new(0.1, -0.2, 0.05, 0.3, -0.1);
    let v = Vector::<5>::new(0.5, -1.0, 0.7, 0.2, 1.5);
    let before = allocations();
    let mut energy = 0.0;
    for _ in 0..100 {
        file.dynamics_terms(
            &q,
            &v,
            &mut terms.mass,
            &mut terms.forces,
            &mut terms.constraint_jacobian,
            &mut terms.constraint_curvature,
        );
        file.input_matrix(&q, &mut b);
        file.constraints(&q, &mut g);
        file.output(&q, &mut y);
        file.output_jacobian(&q, &mut terms.output_jacobian);
        file.output_curvature(&q, &v, &mut terms.output_curvature);
        file.mass_rate_times_v(&q, &v, &mut terms.mass_rate_times_v);
        file.free_momentum_rate_derivative(&q, &v, &v, &mut terms.forces);
        energy += file.energy(&q, &v);
    }
    let counted = allocations() - before;
    assert!(energy.is_finite());
    assert_eq!(
        counted, 0,
        "heap allocations in 100 evaluations of every exact term"
    );
}
