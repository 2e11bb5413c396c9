//! `cargo bench --bench sweep`: the throughput of `funnelrt sweep` on B-mismatch (3 s at 1 kHz,
//! one controller, ff+fb): a one-draw sweep and a batch of draws, each on 1 and on 2 threads in
//! the same run, with draws per second and the parallel efficiency T(1)/T(2), with and without
//! the law's one-time setup (the batch minus the one-draw sweep).
//!
//! The feedforward table is solved once before timing (as the sweep does); every timed run
//! includes setting the law up once for the nominal model (as the sweep does). The machine is
//! shared: the load average is printed next to the figures, which are upper bounds on the
//! time when it is above the core count.

use std::path::PathBuf;
use std::time::Instant;

use funnelrt::sweep::{PreparedSweep, SweepSettings};
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::scenario::Scenario;
use funnelrt_shared::sweep::RangeSet;

/// Draws of the batch.
const BATCH: usize = 200;
/// Repetitions of the one-draw sweep (the median is used).
const SINGLE_REPEATS: usize = 15;

fn load_average() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_else(|_| "unknown".into())
}

fn settings(draws: usize) -> SweepSettings {
    SweepSettings {
        draws,
        seed: 1,
        controllers: vec![ControllerChoice::FfFb],
        ranges: RangeSet::Moderate,
        threads: 1,
        progress: false,
        falsify: false,
    }
}

fn seconds(sweep: &PreparedSweep, threads: usize) -> f64 {
    let start = Instant::now();
    let result = sweep.run(threads).expect("the sweep runs");
    let secs = start.elapsed().as_secs_f64();
    std::hint::black_box(result.rows.len());
    secs
}

fn main() {
    // `cargo bench` passes `--bench`; `cargo test --benches` runs this once as a smoke test.
    let quick = !std::env::args().any(|a| a == "--bench");
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("scenarios/b-mismatch.toml");
    let scenario = Scenario::load(path).unwrap_or_else(|e| panic!("{e}"));
    let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
    println!("sweep throughput, B-mismatch, ff+fb, 3 s at 1 kHz per draw ({cores} cores)");
    println!("load average before: {}", load_average());

    let one = settings(1);
    let single = PreparedSweep::new(&scenario, &one).expect("prepared");
    let draws = if quick { 4 } else { BATCH };
    let batch = settings(draws);
    let sweep = PreparedSweep::new(&scenario, &batch).expect("prepared");
    let repeats = if quick { 1 } else { SINGLE_REPEATS };
    let mut per_thread = Vec::new();
    for threads in [1, 2] {
        // The law setup (once per sweep, serial) is what a one-draw sweep costs beyond its draw;
        // the batch minus the one-draw sweep is the cost of draws - 1 draws alone.
        let mut times: Vec<f64> = (0..repeats).map(|_| seconds(&single, threads)).collect();
        times.sort_by(f64::total_cmp);
        let t_one = times[times.len() / 2];
        let t_batch = seconds(&sweep, threads);
        let t_draws = (t_batch - t_one).max(f64::MIN_POSITIVE);
        println!(
            "  {threads} thread(s): one-draw sweep {:>7.1} ms (median of {repeats}, law setup included); \
             {draws} draws {:>6.3} s = {:>6.1} draws/s with the setup, {:>6.1} draws/s \
             ({:.2} ms/draw) without",
            1e3 * t_one,
            t_batch,
            draws as f64 / t_batch,
            (draws - 1) as f64 / t_draws,
            1e3 * t_draws / (draws - 1) as f64,
        );
        per_thread.push((t_batch, t_draws));
    }
    let ((b1, d1), (b2, d2)) = (per_thread[0], per_thread[1]);
    println!(
        "  parallel efficiency T(1 thread)/T(2 threads): {:.2}x with the setup, {:.2}x draws alone \
         (goal >= 1.7x); 2 threads: {:.0} draws/s (goal >= 100)",
        b1 / b2,
        d1 / d2,
        (draws - 1) as f64 / d2,
    );
    println!("load average after: {}", load_average());
}
