//! `cargo run --release -p funnelrt-plant --example step_count [STEPS]`: integrates the
//! B-mismatch plant for STEPS projected RK4 steps of 1 ms (default 1000) and prints the final
//! state to 17 digits. Made to be run under `valgrind --tool=callgrind`, whose instruction
//! counts compare the cost of a plant step before and after a change independently of machine
//! load, and whose printed state shows how far a change moved the trajectory.

use std::path::PathBuf;

use funnelrt_plant::ProjectedRk4;
use funnelrt_shared::model::Vector;
use funnelrt_shared::scenario::{Scenario, System};

fn main() {
    let steps: usize = std::env::args()
        .nth(1)
        .map_or(1000, |s| s.parse().expect("STEPS is a count"));
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scenarios/b-mismatch.toml");
    let scenario = Scenario::load(path).unwrap_or_else(|e| panic!("{e}"));
    let System::FiveBar { plant, rest, .. } = scenario.system else {
        panic!("b-mismatch is a five-bar")
    };
    let rk = ProjectedRk4::default();
    let (mut q, mut v) = (rest, Vector::<5>::from([1.2, -0.8, 0.0, 0.0, 2.0]));
    rk.project(&plant, &mut q, &mut v)
        .expect("consistent start");
    for k in 0..steps {
        let t = k as f64 * 1e-3;
        let u = Vector::<2>::new(0.03 * (3.0 * t).sin(), -0.02 * (5.0 * t).cos());
        rk.step(&plant, &mut q, &mut v, &u, &Vector::zeros(), 1e-3)
            .expect("step");
    }
    println!("q = {:?}", q.as_slice());
    println!("v = {:?}", v.as_slice());
}
