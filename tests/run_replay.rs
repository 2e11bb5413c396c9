//! `funnelrt run --plant replay:<controller.csv>`: our plant process publishes the measured
//! states a recorded controller ran its law on, in order at the rate, whatever the controller
//! commands. The same controller, fed the states it once answered, commands what it commanded
//! then, bit for bit: a regression check for control-law changes that needs no plant. The
//! recorded run is B-mismatch's scenario plant, sensor noise included. The replay runs in
//! lock-step (the next state once the answer to the last arrived), so the whole run is
//! compared, every state, on a loaded machine too.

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

/// The stale threshold of both runs (periods): far beyond any stall of the machine, so that
/// neither controller ever calls a state stale and resumes its law after a gap, which would
/// make its commands depend on the timing of that run and not only on the states answered.
const STALE_PERIODS: &str = "100000";

#[test]
fn a_replayed_recording_makes_the_controller_command_bit_for_bit_what_it_commanded() {
    let dir = common::out_dir("run_replay");
    let scenario = common::with_horizon("b-mismatch.toml", 2.2, &dir);
    let (recorded, replayed) = (dir.join("recorded"), dir.join("replayed"));
    assert!(common::run_launcher(
        &scenario,
        &recorded,
        "replay_rec",
        &[
            "--controller",
            "ff+fb",
            "--plant",
            "scenario",
            "--stale-periods",
            STALE_PERIODS
        ]
    ));
    let replay = format!("replay:{}", recorded.join("controller.csv").display());
    // Replayed state i is the i-th state the recorded controller ran its law on.
    let recorded_commands: Vec<Vec<String>> = commands(&recorded).into_values().collect();
    let states = recorded_commands.len() as u64;
    assert!(states > 1000, "only {states} states recorded");

    // In lock-step every replayed state is answered, in order, whatever the load: the whole
    // run is compared.
    assert!(common::run_launcher(
        &scenario,
        &replayed,
        "replay_play",
        &[
            "--controller",
            "ff+fb",
            "--plant",
            &replay,
            "--stale-periods",
            STALE_PERIODS
        ]
    ));
    let replayed_commands = commands(&replayed);
    let answered: Vec<u64> = replayed_commands.keys().copied().collect();
    assert_eq!(
        answered,
        (0..states).collect::<Vec<_>>(),
        "every replayed state answered, in order"
    );
    let equal = (0..states)
        .take_while(|&k| recorded_commands[k as usize] == replayed_commands[&k])
        .count();
    println!("replay: {equal} of {states} commands equal bit for bit");
    for k in 0..states {
        assert_eq!(
            recorded_commands[k as usize], replayed_commands[&k],
            "command answering replayed state {k}"
        );
    }
    let plant = common::json(&replayed.join("plant.json"));
    assert_eq!(
        plant["completed"], true,
        "the replay reached its end: {plant}"
    );
}
