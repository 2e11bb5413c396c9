//! The pipeline on a mechanism file (issue 26): `model = "../mechanisms/fivebar.xml"` runs
//! benchmark B-mismatch through the same feedforward, law and plant as the built-in five-bar,
//! with the same figures.

use std::path::PathBuf;
use std::time::Instant;

use funnelrt::simulate::simulate_scenario;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::{Scenario, System};

mod common;

fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

fn out_dir(test: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("mechanism-{test}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// |a − b| relative to |b|: "equal to 4 digits" is below 5e-5.
fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / b.abs()
}

#[test]
fn b_mismatch_on_fivebar_xml_gives_the_builtin_max_error_and_margin_to_four_digits() {
    let start = Instant::now();
    let file = Scenario::load(root().join("scenarios/b-mismatch-file.toml"))
        .unwrap_or_else(|e| panic!("{e}"));
    eprintln!(
        "b-mismatch-file.toml read and both models built in {:.3} s",
        start.elapsed().as_secs_f64()
    );
    assert!(matches!(file.system, System::Tree5 { .. }));
    // The built-in B-mismatch itself, its l2 +1 % included.
    let builtin =
        Scenario::load(root().join("scenarios/b-mismatch.toml")).unwrap_or_else(|e| panic!("{e}"));
    for choice in [ControllerChoice::FfFb, ControllerChoice::Fb] {
        let name = choice.name();
        let ours = simulate_scenario(&file, choice, &out_dir(&format!("file-{name}")))
            .unwrap_or_else(|e| panic!("file model, {name}: {e}"));
        let theirs = simulate_scenario(&builtin, choice, &out_dir(&format!("builtin-{name}")))
            .unwrap_or_else(|e| panic!("built-in model, {name}: {e}"));
        eprintln!(
            "{name}: max |e| file {:.6e} built-in {:.6e}; margin file {:.6e} built-in {:.6e}",
            ours.max_e, theirs.max_e, ours.min_margin, theirs.min_margin
        );
        assert!(
            relative(ours.max_e, theirs.max_e) < 5e-5,
            "{name}: max |e| {} against {}",
            ours.max_e,
            theirs.max_e
        );
        assert!(
            relative(ours.min_margin, theirs.min_margin) < 5e-5,
            "{name}: margin {} against {}",
            ours.min_margin,
            theirs.min_margin
        );
        assert_eq!(ours.funnel_breaches, 0, "{name} stays in the funnel");
    }
}

#[test]
fn a_bad_plant_attribute_names_the_key_and_what_is_allowed() {
    let path = root().join("scenarios/b-mismatch-file.toml");
    let text = std::fs::read_to_string(&path).unwrap();
    for (from, to, wanted) in [
        (
            "\"wrist.stiffness\"",
            "\"wrist.stifness\"",
            "wrist.stifness",
        ),
        (
            "\"wrist.stiffness\"",
            "\"elbow.stiffness\"",
            "no <joint> named `elbow`",
        ),
        (
            "\"tool.mass\" = 0.48",
            "\"tool.mass\" = -1.0",
            "plant.params.\"tool.mass\"",
        ),
        (
            "model = \"../mechanisms/fivebar.xml\"",
            "model = \"../mechanisms/missing.xml\"",
            "missing.xml",
        ),
    ] {
        let changed = text.replace(from, to);
        assert_ne!(changed, text);
        let e = Scenario::parse(&changed, &path).expect_err(to).to_string();
        assert!(
            e.contains("b-mismatch-file.toml") && e.contains(wanted),
            "{e}"
        );
    }
}

#[test]
fn simulate_exits_1_naming_the_scenario_the_key_and_the_mechanism_files_line() {
    let dir = common::out_dir("mechanism_bad_files");
    std::fs::create_dir_all(&dir).unwrap();
    let text = std::fs::read_to_string(root().join("scenarios/b-mismatch-file.toml")).unwrap();
    let fivebar = root().join("mechanisms/fivebar.xml");
    let broken = dir.join("broken.xml");
    std::fs::write(
        &broken,
        std::fs::read_to_string(&fivebar)
            .unwrap()
            .replace("axis=\"0 0 1\" stiffness", "axis=\"0 1 0\" stiffness"),
    )
    .unwrap();
    for (name, model, from, to, wanted) in [
        (
            "key",
            fivebar.display().to_string(),
            "\"wrist.damping\"",
            "\"wrist.dampng\"",
            vec!["key.toml", "wrist.dampng", "ELEMENT.ATTRIBUTE"],
        ),
        (
            "axis",
            broken.display().to_string(),
            "",
            "",
            vec!["axis.toml", "broken.xml:", "axis"],
        ),
    ] {
        let scenario = dir.join(format!("{name}.toml"));
        let changed = text
            .replace("../mechanisms/fivebar.xml", &model)
            .replace(from, to);
        std::fs::write(&scenario, changed).unwrap();
        let out = common::funnelrt(&[
            "simulate",
            scenario.to_str().unwrap(),
            "--out",
            dir.join(name).to_str().unwrap(),
        ]);
        let stderr = common::text(&out.stderr);
        assert_eq!(out.status.code(), Some(1), "{name}: {stderr}");
        for w in wanted {
            assert!(stderr.contains(w), "{name}: `{w}` not in {stderr}");
        }
    }
}

#[test]
fn c_mismatch_on_arm3_xml_leaves_the_funnel_with_ff_alone_and_holds_it_with_fb_and_ff_plus_fb() {
    let s =
        Scenario::load(root().join("scenarios/c-mismatch.toml")).unwrap_or_else(|e| panic!("{e}"));
    assert!(matches!(s.system, System::Tree3 { .. }));
    let run = |choice: ControllerChoice| {
        let name = choice.name();
        let out = out_dir(&format!("c-mismatch-{name}"));
        let summary = match simulate_scenario(&s, choice, &out) {
            Ok(summary) => summary,
            Err(funnelrt::simulate::SimError::Run { summary, .. }) => *summary,
            Err(e) => panic!("{name}: {e}"),
        };
        eprintln!(
            "C-mismatch {name}: max |e| {:.7e} m, min margin {:.4}",
            summary.max_e, summary.min_margin
        );
        summary
    };
    let ff = run(ControllerChoice::Ff);
    assert!(ff.min_margin < 0.0, "ff alone leaves the funnel");
    let fb = run(ControllerChoice::Fb);
    let both = run(ControllerChoice::FfFb);
    for (name, summary) in [("fb", &fb), ("ff+fb", &both)] {
        assert!(summary.min_margin > 0.0, "{name} holds the funnel");
        assert_eq!(summary.funnel_breaches, 0, "{name}");
    }
    assert!(
        both.max_e <= fb.max_e,
        "ff+fb {} against fb {}",
        both.max_e,
        fb.max_e
    );
    // The whole run's max |e| is the 1 mm start's transient at t ~ 0.1 s, while the reference
    // rests and u_ff holds the rest: the same for both laws (they differ by 1e-9 m there).
    // During the motion, t in [1, 2] s, the feedforward carries the tip: ff+fb's max |e| is
    // measurably smaller (8.56e-4 against 9.98e-4 m when written).
    let motion =
        |name: &str| max_error_between(&out_dir_of(&format!("c-mismatch-{name}")), 1.0, 2.0);
    let (fb_motion, both_motion) = (motion("fb"), motion("ff+fb"));
    eprintln!(
        "C-mismatch max |e| during the motion: fb {fb_motion:.4e}, ff+fb {both_motion:.4e} m"
    );
    assert!(
        fb_motion > 0.0 && both_motion > 0.0,
        "run.csv has the motion's rows"
    );
    assert!(
        both_motion <= 0.9 * fb_motion,
        "ff+fb {both_motion} against fb {fb_motion} during the motion"
    );
}

/// The run directory of `test` (as [`out_dir`] names it), without clearing it.
fn out_dir_of(test: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("mechanism-{test}"))
}

/// The largest `e_norm` of the run's `run.csv` in `out` with `t` in [t0, t1] (s).
fn max_error_between(out: &std::path::Path, t0: f64, t1: f64) -> f64 {
    let text = std::fs::read_to_string(out.join("run.csv")).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let column = |name: &str| header.iter().position(|h| *h == name).unwrap();
    let (t, e) = (column("t"), column("e_norm"));
    lines
        .map(|l| l.split(',').collect::<Vec<_>>())
        .filter_map(|row| Some((row[t].parse::<f64>().ok()?, row[e].parse::<f64>().ok()?)))
        .filter(|&(time, err)| (t0..=t1).contains(&time) && err.is_finite())
        .map(|(_, err)| err)
        .fold(0.0, f64::max)
}

/// The arm's zero dynamics at rest in closed form, from the rods alone (independent of the
/// file's tree walk): with the output point (at `site` m along link 3 from joint 3) held still,
/// joint 3's row of M q̈ = f (no motor, no loop) linearizes at rest to m s² + d3 s + k3 = 0, with
/// m = e3ᵀ M(q0) t and t the direction of q that keeps the point still, t3 = 1. Roots (re, im),
/// largest real part first.
fn arm3_zero_dynamics(site: f64) -> [(f64, f64); 2] {
    let (l, m, k3, d3) = ([0.30, 0.30, 0.15], [1.0, 0.8, 0.2], 0.05, 0.002);
    let q0 = [0.3, 1.2, 0.0];
    let th = [q0[0], q0[0] + q0[1], q0[0] + q0[1] + q0[2]];
    let perp = |a: f64| [-a.sin(), a.cos()];
    // ∂p/∂q_k of a point at `along` on link `link`: the links from k to it turn about joint k.
    let column = |link: usize, along: f64, k: usize| -> [f64; 2] {
        if k > link {
            return [0.0, 0.0];
        }
        let mut c = [0.0, 0.0];
        for (j, lj) in l.iter().enumerate().take(link).skip(k) {
            let u = perp(th[j]);
            c = [c[0] + lj * u[0], c[1] + lj * u[1]];
        }
        let u = perp(th[link]);
        [c[0] + along * u[0], c[1] + along * u[1]]
    };
    let mut mass = [[0.0; 3]; 3];
    for i in 0..3 {
        let inertia = m[i] * l[i] * l[i] / 12.0;
        for (r, row) in mass.iter_mut().enumerate() {
            for (c, entry) in row.iter_mut().enumerate() {
                let (jr, jc) = (column(i, l[i] / 2.0, r), column(i, l[i] / 2.0, c));
                let turns = f64::from(u8::from(r <= i && c <= i));
                *entry += m[i] * (jr[0] * jc[0] + jr[1] * jc[1]) + inertia * turns;
            }
        }
    }
    let h = [column(2, site, 0), column(2, site, 1), column(2, site, 2)];
    // [h0 h1] (t1, t2) = −h2 by Cramer's rule.
    let det = h[0][0] * h[1][1] - h[1][0] * h[0][1];
    let t1 = (-h[2][0] * h[1][1] + h[1][0] * h[2][1]) / det;
    let t2 = (-h[0][0] * h[2][1] + h[2][0] * h[0][1]) / det;
    let inertia = mass[2][0] * t1 + mass[2][1] * t2 + mass[2][2];
    let disc = d3 * d3 - 4.0 * inertia * k3;
    let re = -d3 / (2.0 * inertia);
    if disc >= 0.0 {
        let w = disc.sqrt() / (2.0 * inertia).abs();
        [(re + w, 0.0), (re - w, 0.0)]
    } else {
        let w = (-disc).sqrt() / (2.0 * inertia).abs();
        [(re, w), (re, -w)]
    }
}

#[test]
fn setup_detects_the_zero_dynamics_phase_of_b_and_of_the_arm_with_its_eigenvalues() {
    use funnelrt_controller::feedforward::phase::{PhaseKind, rest_phase};
    let phase = |name: &str| {
        let s =
            Scenario::load(root().join("scenarios").join(name)).unwrap_or_else(|e| panic!("{e}"));
        rest_phase(&s).unwrap_or_else(|e| panic!("{name}: {e}"))
    };
    // B: the saddle of docs/benchmark-systems.md (+11.7, −7.4 1/s), and the built-in model's to 1e-6.
    let file = phase("b-mismatch-file.toml");
    let builtin = phase("b-mismatch.toml");
    eprintln!("B from fivebar.xml: {}", file.describe());
    eprintln!("B built in:         {}", builtin.describe());
    assert_eq!(file.kind, PhaseKind::Saddle);
    assert_eq!(file.eigenvalues.len(), 2);
    assert!(
        (file.eigenvalues[0].0 - 11.7).abs() < 0.05,
        "{:?}",
        file.eigenvalues
    );
    assert!(
        (file.eigenvalues[1].0 + 7.4).abs() < 0.05,
        "{:?}",
        file.eigenvalues
    );
    for (a, b) in file.eigenvalues.iter().zip(&builtin.eigenvalues) {
        assert!(relative(a.0, b.0) < 1e-6, "{a:?} against {b:?}");
    }
    // The arm: the rods' closed form, tip (a saddle) and midpoint (stable, complex).
    for (name, site, kind) in [
        ("c-nominal.toml", 0.15, PhaseKind::Saddle),
        ("c-mismatch.toml", 0.15, PhaseKind::Saddle),
        ("c-midpoint.toml", 0.09, PhaseKind::MinimumPhase),
    ] {
        let ours = phase(name);
        let closed = arm3_zero_dynamics(site);
        eprintln!("{name}: {} (closed form {closed:?})", ours.describe());
        assert_eq!(ours.kind, kind, "{name}");
        for (a, b) in ours.eigenvalues.iter().zip(&closed) {
            assert!(
                (a.0 - b.0).abs() < 1e-6 * (1.0 + b.0.abs())
                    && (a.1 - b.1).abs() < 1e-6 * (1.0 + b.1.abs()),
                "{name}: {a:?} against the closed form {b:?}"
            );
        }
    }
}

/// Runs `choice` on scenario `name`, the summary also when the run left the funnel.
fn summary_of(name: &str, choice: ControllerChoice) -> funnelrt::record::Summary {
    let s = Scenario::load(root().join("scenarios").join(name)).unwrap_or_else(|e| panic!("{e}"));
    let out = out_dir(&format!("{name}-{}", choice.name()));
    let summary = match simulate_scenario(&s, choice, &out) {
        Ok(summary) => summary,
        Err(funnelrt::simulate::SimError::Run { summary, .. }) => *summary,
        Err(e) => panic!("{name} {}: {e}", choice.name()),
    };
    eprintln!(
        "{name} {}: max |e| {:.7e} m, min margin {:.4}, breaches {}, certificate {}",
        choice.name(),
        summary.max_e,
        summary.min_margin,
        summary.funnel_breaches,
        summary
            .certificate
            .as_ref()
            .map_or("none".into(), |c| c.to_string())
    );
    summary
}

#[test]
fn c_nominal_with_ff_plus_fb_tracks_the_arms_tip_to_a_micrometre() {
    let both = summary_of("c-nominal.toml", ControllerChoice::FfFb);
    assert!(both.max_e <= 1e-6, "max |e| {} m", both.max_e);
    assert_eq!(both.funnel_breaches, 0);
}

#[test]
fn c_midpoint_is_held_by_the_minimum_phase_law_with_and_without_the_feedforward() {
    for choice in [ControllerChoice::Fb, ControllerChoice::FfFb] {
        let s = summary_of("c-midpoint.toml", choice);
        assert!(s.min_margin > 0.0, "{} holds the funnel", choice.name());
        assert_eq!(s.funnel_breaches, 0, "{}", choice.name());
        // The minimum-phase law's certificate: every hypothesis named with its standing, and
        // on the arm's midpoint every one holds (stable internal dynamics for the nominal and
        // the true plant, an invertible decoupling matrix, the true gain as applied positive).
        let certificate = &s.certificate.as_ref().expect("a certificate")["minimum_phase"];
        let claims = certificate["claims"].as_array().expect("claims");
        let named = |label: &str| {
            claims
                .iter()
                .find(|c| c["hypothesis"].as_str().unwrap().starts_with(label))
                .unwrap_or_else(|| panic!("{label} in {certificate}"))
        };
        for (label, standing) in [
            ("(F)", "proven"),
            ("(Z)", "checked"),
            ("(Z')", "estimated"),
            ("(S)", "checked"),
            ("(S')", "estimated"),
            ("(D)", "checked"),
        ] {
            let claim = named(label);
            assert_eq!(claim["standing"], standing, "{claim}");
            assert_eq!(claim["holds"], true, "{claim}");
        }
        assert!(named("(Z)")["detail"].as_str().unwrap().contains("1/s"));
        assert_eq!(certificate["covered"], true, "{certificate}");
    }
}

#[test]
fn simulate_prints_the_phase_and_refuses_a_law_that_does_not_fit_it() {
    let dir = common::out_dir("mechanism_phase_law");
    let text = std::fs::read_to_string(root().join("scenarios/c-midpoint.toml")).unwrap();
    let changed = text
        .replace("law = \"minimum-phase\"", "law = \"non-minimum-phase\"")
        .replace(
            "../mechanisms/",
            &format!("{}/mechanisms/", root().display()),
        );
    assert_ne!(changed, text);
    let scenario = dir.join("wrong-law.toml");
    std::fs::write(&scenario, changed).unwrap();
    let out = common::funnelrt(&[
        "simulate",
        scenario.to_str().unwrap(),
        "--controller",
        "fb",
        "--out",
        dir.join("run").to_str().unwrap(),
    ]);
    let (stdout, stderr) = (common::text(&out.stdout), common::text(&out.stderr));
    assert_eq!(out.status.code(), Some(1), "{stdout}{stderr}");
    assert!(
        stderr.contains("funnelrt: zero dynamics at rest: eigenvalues -8.667±18.927i 1/s"),
        "{stderr}"
    );
    for wanted in [
        "wrong-law.toml",
        "law = \"non-minimum-phase\"",
        "set law = \"minimum-phase\"",
    ] {
        assert!(stderr.contains(wanted), "`{wanted}` not in {stderr}");
    }
}

/// `funnelrt run` prints the certificate of a file scenario's law on stderr and records it in
/// summary.json as `funnelrt simulate` does: the minimum-phase law's claims on C-midpoint, the
/// non-minimum-phase run verdict on C-mismatch. Only the certificate is asserted (computed at
/// setup from the table and the models), not the run's timing.
#[test]
fn funnelrt_run_prints_and_records_the_certificate_of_a_file_scenario_as_simulate_does() {
    for (name, key, line) in [
        (
            "c-midpoint.toml",
            "minimum_phase",
            "funnelrt run: minimum-phase certificate: run ",
        ),
        ("c-mismatch.toml", "run", "funnelrt run: run "),
    ] {
        let dir = common::out_dir(&format!("run_certificate_{name}"));
        let out = dir.join("run");
        let log = dir.join("stderr.txt");
        let prefix = common::unique_prefix("run_certificate");
        let mut child = std::process::Command::new(common::funnelrt_bin())
            .args([
                "run",
                common::scenario(name).to_str().unwrap(),
                "--out",
                out.to_str().unwrap(),
                "--services",
                &prefix,
                "--wait",
                "sleep",
                "--controller",
                "ff+fb",
            ])
            .stdin(std::process::Stdio::null())
            .stderr(std::fs::File::create(&log).unwrap())
            .spawn()
            .expect("funnelrt runs");
        let code = common::wait_bounded_code(&mut child, std::time::Duration::from_secs(400));
        let stderr = std::fs::read_to_string(&log).unwrap();
        assert!(
            matches!(code, Some(0 | 3)),
            "{name}: exit {code:?}\n{stderr}"
        );
        let printed = stderr
            .lines()
            .find(|l| l.starts_with(line))
            .unwrap_or_else(|| panic!("{name}: no `{line}` line in\n{stderr}"));
        println!("{name}: {printed}");
        assert!(printed.contains("covered"), "{printed}");
        let summary = common::json(&out.join("summary.json"));
        let recorded = &summary["certificate"][key];
        assert!(
            recorded["covered"].is_boolean() && recorded["claims"].is_array(),
            "{name}: summary.json certificate.{key} = {recorded}"
        );
    }
}
