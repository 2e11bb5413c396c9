//! `cargo bench --bench bvp`: the inverse-model BVP of B (stable inversion, tol 1e-8, the
//! default generator options) timed in funnelrt, then the same BVP solved by
//! `scipy.integrate.solve_bvp` (`benches/scipy_bvp.py`, same initial mesh, same tolerance)
//! in the same run, side by side. The scipy half needs `python3` with scipy
//! (`pip install scipy`); without it the bench says so and prints the funnelrt half only.
//!
//! Times are the fastest of several runs (the machine is shared; the minimum is the least
//! disturbed). Options: `FUNNELRT_BVP_RUNS` (default 10), `FUNNELRT_SCIPY_RUNS` (default 3).

use std::path::PathBuf;
use std::process::Command;
use std::time::Instant;

use funnelrt_controller::feedforward::{GeneratorOptions, generate};
use funnelrt_shared::scenario::Scenario;

fn runs(var: &str, default: usize) -> usize {
    std::env::var(var)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

fn main() {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let scenario = Scenario::load(root.join("scenarios/b-nominal.toml")).expect("scenario");
    let opts = GeneratorOptions::default();
    let n = runs("FUNNELRT_BVP_RUNS", 10);
    let mut best_solve = f64::INFINITY;
    let mut best_total = f64::INFINITY;
    let mut last = None;
    for _ in 0..n {
        let start = Instant::now();
        let g = generate(&scenario, &opts, &mut |_| {}).expect("B BVP solves");
        best_total = best_total.min(start.elapsed().as_secs_f64());
        best_solve = best_solve.min(g.report.solve_seconds);
        last = Some(g);
    }
    let g = last.expect("at least one run");
    let r = &g.report;
    println!(
        "B inverse-model BVP, tol {:.0e}, {}:",
        opts.bvp.tol, r.boundary
    );
    println!(
        "  funnelrt solve     {:8.4} s  (fastest of {n}; nodes {}, max interval RMS residual {:.3e}, collocation residual {:.1e}, F evaluations {})",
        best_solve, r.nodes, r.rms_residual, r.newton_residual, r.rate_evaluations
    );
    println!(
        "  funnelrt + table   {:8.4} s  ({} rows with relative-degree checks)",
        best_total,
        g.table.len()
    );

    // The same BVP in scipy, compared against this table.
    let csv = std::env::temp_dir().join("funnelrt-bvp-bench-b.csv");
    g.table.write_csv(&csv).expect("csv");
    let script = root.join("benches/scipy_bvp.py");
    let scipy_runs = runs("FUNNELRT_SCIPY_RUNS", 3).to_string();
    let out = Command::new("python3")
        .arg(&script)
        .args([
            "--tol",
            &format!("{:e}", opts.bvp.tol),
            "--repeat",
            &scipy_runs,
        ])
        .arg("--compare")
        .arg(&csv)
        .output();
    match out {
        Ok(o) if o.status.success() => {
            let text = String::from_utf8_lossy(&o.stdout);
            let seconds = text
                .split_whitespace()
                .find_map(|w| w.strip_prefix("seconds=")?.parse::<f64>().ok());
            for line in text.lines() {
                println!("  {line}");
            }
            if let Some(s) = seconds {
                println!(
                    "  scipy solve_bvp    {s:8.4} s  (fastest of {scipy_runs})\n  speedup            {:8.1}x (scipy / funnelrt solve)",
                    s / best_solve
                );
            }
        }
        Ok(o) => println!(
            "  scipy half not run: {} exited with {}: {}",
            script.display(),
            o.status,
            String::from_utf8_lossy(&o.stderr)
                .lines()
                .last()
                .unwrap_or("")
        ),
        Err(e) => println!("  scipy half not run: python3: {e}"),
    }
}
