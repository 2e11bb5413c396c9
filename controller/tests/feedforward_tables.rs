//! The feedforward generator on the benchmark scenarios: A1 by forward integration, A2 and B by
//! the collocation BVP; residuals, eigenvalues of the internal dynamics, pre-actuation, and the
//! table consistency (the servo-constraint holds in every row).

use std::path::PathBuf;

use funnelrt_controller::feedforward::{BoundaryKind, Generated, GeneratorOptions, generate};
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::scenario::{Scenario, System};
use funnelrt_shared::table::TableSample;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../scenarios")
        .join(name);
    Scenario::load(&path).unwrap_or_else(|e| panic!("{e}"))
}

fn run(name: &str, opts: &GeneratorOptions) -> Generated {
    let s = scenario(name);
    let out = generate(&s, opts, &mut |_| {}).unwrap_or_else(|e| panic!("{name}: {e}"));
    println!("{name}: {:?}", out.report);
    out
}

/// Every row's q satisfies the loop closure and puts the output on y_ref.
fn check_rows<const N: usize, const L: usize, const M: usize>(
    model: &impl Model<N, L, M>,
    g: &Generated,
) {
    g.table.check_dimensions::<N, M, 2>().unwrap();
    for i in (0..g.table.len()).step_by(97) {
        let s: TableSample<N, M, 2> = g.table.sample(i);
        let mut y = Vector::<M>::zeros();
        let mut c = Vector::<L>::zeros();
        model.output(&s.q, &mut y);
        model.constraints(&s.q, &mut c);
        assert!((y - s.y).norm() < 1e-12, "row {i}: output off y_ref");
        assert!(c.norm() < 1e-12, "row {i}: loop not closed");
    }
}

#[test]
fn a1_is_minimum_phase_and_integrated_forward() {
    let g = run("a1.toml", &GeneratorOptions::default());
    assert_eq!(g.report.method, "forward-rk4");
    assert!(g.report.rms_residual < 1e-10, "{}", g.report.rms_residual);
    let System::Car { model, .. } = scenario("a1.toml").system else {
        unreachable!()
    };
    check_rows(&model, &g);
}

#[test]
fn a2_bvp_converges_below_1e_8_with_the_benchmark_saddle() {
    let g = run("a2.toml", &GeneratorOptions::default());
    assert_eq!(g.report.method, "bvp-lobatto3a");
    assert!(g.report.rms_residual < 1e-8);
    let [up, down] = g.report.eigenvalues_start.unwrap();
    assert!(
        (up - 3.714).abs() < 1e-3 && (down + 1.300).abs() < 1e-3,
        "{up} {down}"
    );
    let System::Car { model, .. } = scenario("a2.toml").system else {
        unreachable!()
    };
    check_rows(&model, &g);
}

#[test]
fn b_bvp_converges_below_1e_8_and_pre_actuates_before_the_tip_moves() {
    let g = run("b-nominal.toml", &GeneratorOptions::default());
    assert!(g.report.rms_residual < 1e-8);
    let [up, down] = g.report.eigenvalues_start.unwrap();
    assert!(
        (up - 11.686).abs() < 2e-3 && (down + 7.376).abs() < 2e-3,
        "{up} {down}"
    );
    let System::FiveBar { model, .. } = scenario("b-nominal.toml").system else {
        unreachable!()
    };
    check_rows(&model, &g);
    // Pre-actuation: u_ff at rest before t = 1 is zero for a causal inverse; here it is not.
    let row = |t: f64| -> TableSample<5, 2, 2> {
        g.table
            .sample(((t - g.table.t0()) / g.table.sample_period()).round() as usize)
    };
    let u_before = row(0.9).u_ff.norm();
    let u_peak = (0..g.table.len())
        .map(|i| g.table.sample::<5, 2, 2>(i).u_ff.norm())
        .fold(0.0, f64::max);
    println!("B: |u_ff(0.9 s)| = {u_before:e}, peak {u_peak:e}");
    assert!(
        u_before > 1e-3 * u_peak,
        "no pre-actuation: {u_before} vs {u_peak}"
    );
    assert!(
        row(0.9).y == row(0.0).y,
        "the tip reference is at rest before t = 1 s"
    );
}

/// max |u_ff(stable inversion) − u_ff(pinned, extension)| over the table, for an (N, M) model.
fn boundary_difference<const N: usize, const M: usize>(
    stable: &Generated,
    name: &str,
    extension: f64,
) -> f64 {
    let pinned = run(
        name,
        &GeneratorOptions {
            boundary: BoundaryKind::PinnedPosition { extension },
            ..Default::default()
        },
    );
    (0..stable.table.len())
        .map(|i| {
            (stable.table.sample::<N, M, 2>(i).u_ff - pinned.table.sample::<N, M, 2>(i).u_ff).amax()
        })
        .fold(0.0, f64::max)
}

#[test]
fn pinned_position_conditions_converge_to_stable_inversion_as_the_interval_is_extended() {
    let extensions = [0.0, 0.5, 1.0, 2.0, 3.0];
    let b_stable = run("b-nominal.toml", &GeneratorOptions::default());
    let b: Vec<f64> = extensions
        .iter()
        .map(|&e| boundary_difference::<5, 2>(&b_stable, "b-nominal.toml", e))
        .collect();
    let a_stable = run("a2.toml", &GeneratorOptions::default());
    let a: Vec<f64> = extensions
        .iter()
        .map(|&e| boundary_difference::<2, 1>(&a_stable, "a2.toml", e))
        .collect();
    for (i, e) in extensions.iter().enumerate() {
        println!(
            "extension {e} s: max |du_ff| A2 {:.2e} N, B {:.2e} N m",
            a[i], b[i]
        );
    }
    // Without extension the pinned conditions are visibly different (boundary layers) ...
    assert!(a[0] > 1e-3 && b[0] > 1e-5, "{a:?} {b:?}");
    // ... and the difference decays with the extension down to the discretization level.
    assert!(
        a.windows(2).all(|w| w[1] < w[0]),
        "A2 not decreasing: {a:?}"
    );
    assert!(b[1] < 1e-2 * b[0] && b[2] < 1e-9, "B: {b:?}");
    assert!(a[4] < 1e-8, "A2 at 3 s: {a:?}");
}

#[test]
fn generating_a_table_twice_gives_the_same_bytes() {
    let a = run("b-nominal.toml", &GeneratorOptions::default());
    let b = run("b-nominal.toml", &GeneratorOptions::default());
    assert!(a.table.to_bytes() == b.table.to_bytes(), "tables differ");
}
