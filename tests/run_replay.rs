//! `funnelrt run --plant replay:<plant.csv>`: our plant process publishes the states of a
//! recorded run in order at the rate, whatever the controller commands. The same controller,
//! fed the states it once answered, commands what it commanded then, bit for bit: a regression
//! check for control-law changes that needs no plant.

mod common;

use std::collections::BTreeMap;
use std::path::Path;

/// The command (u1, u2, uff1, uff2, ufb1, ufb2 as written) the controller sent in answer to each
/// state seq it ran its law on (its first answer to that state).
fn commands(dir: &Path) -> BTreeMap<u64, Vec<String>> {
    let (header, rows) = common::csv(&dir.join("controller.csv"));
    let seqs = common::column(&header, &rows, "state_seq");
    let cols: Vec<Vec<&str>> = ["u1", "u2", "uff1", "uff2", "ufb1", "ufb2"]
        .iter()
        .map(|c| common::column(&header, &rows, c))
        .collect();
    let mut out = BTreeMap::new();
    for (i, seq) in seqs.iter().enumerate() {
        if let Ok(seq) = seq.parse::<u64>() {
            out.entry(seq)
                .or_insert_with(|| cols.iter().map(|c| c[i].to_owned()).collect());
        }
    }
    out
}

/// The states answered without a gap from state 0: the law's filters see the same sequence
/// of states in both runs only up to the first state one of them skipped (machine load).
fn gapless(commands: &BTreeMap<u64, Vec<String>>) -> u64 {
    (0..).take_while(|k| commands.contains_key(k)).count() as u64
}

#[test]
fn a_replayed_recording_makes_the_controller_command_bit_for_bit_what_it_commanded() {
    let dir = common::out_dir("run_replay");
    let scenario = common::with_horizon("b-mismatch.toml", 2.2, &dir);
    let (recorded, replayed) = (dir.join("recorded"), dir.join("replayed"));
    // A noise-free plant: the recorded true states are the states the controller measured.
    assert!(common::run_launcher(
        &scenario,
        &recorded,
        "replay_rec",
        &["--controller", "ff+fb", "--plant", "perturbed"]
    ));
    let replay = format!("replay:{}", recorded.join("plant.csv").display());
    assert!(common::run_launcher(
        &scenario,
        &replayed,
        "replay_play",
        &["--controller", "ff+fb", "--plant", &replay]
    ));

    let (a, b) = (commands(&recorded), commands(&replayed));
    let states = common::csv(&recorded.join("plant.csv")).1.len() as u64;
    let common_prefix = gapless(&a).min(gapless(&b));
    let mut equal = 0;
    for k in 0..common_prefix {
        assert_eq!(a[&k], b[&k], "command answering state {k}");
        equal += 1;
    }
    println!("replay: {equal} of {states} commands equal bit for bit");
    assert!(equal > 0, "no state answered in both runs");
    // Every state answered in both runs in order: the whole run compared. Otherwise say how
    // much of it load left uncompared.
    common::load_guard(
        "run_replay: the whole run",
        "states after the first one skipped by a controller",
        states - common_prefix,
        0,
    );
    // The replayed plant publishes the recording: its log equals the recorded one state for
    // state (q, v, y).
    let (h1, r1) = common::csv(&recorded.join("plant.csv"));
    let (h2, r2) = common::csv(&replayed.join("plant.csv"));
    assert_eq!(r1.len(), r2.len());
    for name in ["q1", "q5", "v3", "y1", "y2"] {
        assert_eq!(
            common::column(&h1, &r1, name),
            common::column(&h2, &r2, name),
            "replayed {name}"
        );
    }
}
