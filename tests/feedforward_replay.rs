//! `simulate --controller ff` on B-nominal: the plant equals the model and starts at the
//! table's initial state, so the open-loop tip error measures how well the table and the
//! zero-order hold represent u_ff (`docs/benchmark-systems.md`, "Conventions of every run").

use std::path::PathBuf;

use funnelrt::simulate::simulate_scenario_with;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_controller::feedforward_law::LookupPoint;
use funnelrt_controller::run_table::FeedforwardOptions;
use funnelrt_shared::scenario::Scenario;

fn run(lookup: LookupPoint) -> f64 {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let s = Scenario::load(root.join("scenarios/b-nominal.toml")).unwrap();
    let out = std::env::temp_dir().join(format!("funnelrt-ff-replay-{lookup:?}"));
    let opts = FeedforwardOptions {
        lookup,
        ..Default::default()
    };
    let summary = simulate_scenario_with(&s, ControllerChoice::Ff, &opts, &out).unwrap();
    println!(
        "B-nominal ff, lookup {lookup:?}: max |e| = {:e} m",
        summary.max_e
    );
    summary.max_e
}

#[test]
fn b_nominal_feedforward_alone_tracks_the_tip_below_a_micrometre_with_the_mid_interval_lookup() {
    let middle = run(LookupPoint::Middle);
    assert!(middle < 1e-6, "max |e| = {middle:e} m");
    // Reading at t_k delays u_ff by half a sample: tens of micrometres
    // (docs/benchmark-systems.md: ≈ 8e-5).
    let start = run(LookupPoint::Start);
    assert!(
        (4e-5..1.6e-4).contains(&start),
        "start-of-interval: {start:e} m"
    );
}
