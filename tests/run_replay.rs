//! `funnelrt run --plant replay:<controller.csv>`: our plant process publishes the measured
//! states a recorded controller ran its law on, in order at the rate, whatever the controller
//! commands. The same controller, fed the states it once answered, commands what it commanded
//! then, bit for bit: a regression check for control-law changes that needs no plant. The
//! recorded run is B-mismatch's scenario plant, sensor noise included.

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
/// of states in both runs only up to the first state the replaying controller skipped
/// (machine load).
fn gapless(commands: &BTreeMap<u64, Vec<String>>) -> u64 {
    (0..).take_while(|k| commands.contains_key(k)).count() as u64
}

/// How often the replay is run when its controller missed the first state.
const REPLAYS: u32 = 3;

#[test]
fn a_replayed_recording_makes_the_controller_command_bit_for_bit_what_it_commanded() {
    let dir = common::out_dir("run_replay");
    let scenario = common::with_horizon("b-mismatch.toml", 2.2, &dir);
    let (recorded, replayed) = (dir.join("recorded"), dir.join("replayed"));
    assert!(common::run_launcher(
        &scenario,
        &recorded,
        "replay_rec",
        &["--controller", "ff+fb", "--plant", "scenario"]
    ));
    let replay = format!("replay:{}", recorded.join("controller.csv").display());
    // Replayed state i is the i-th state the recorded controller ran its law on.
    let recorded_commands: Vec<Vec<String>> = commands(&recorded).into_values().collect();
    let states = recorded_commands.len() as u64;

    // A replaying controller that wakes late for the very first state (machine load at start)
    // never sees state 0 and so nothing can be compared: replay again, up to REPLAYS times,
    // saying so each time.
    let mut attempt = 0;
    let (replayed_commands, compared) = loop {
        attempt += 1;
        assert!(common::run_launcher(
            &scenario,
            &replayed,
            "replay_play",
            &["--controller", "ff+fb", "--plant", &replay]
        ));
        let replayed_commands = commands(&replayed);
        let compared = gapless(&replayed_commands).min(states);
        if compared > 0 || attempt == REPLAYS {
            break (replayed_commands, compared);
        }
        common::say(&format!(
            "run_replay: replay {attempt} of {REPLAYS}: the replaying controller skipped state 0 \
             (machine load); replaying again"
        ));
    };
    for k in 0..compared {
        assert_eq!(
            recorded_commands[k as usize], replayed_commands[&k],
            "command answering replayed state {k}"
        );
    }
    println!("replay: {compared} of {states} commands equal bit for bit");
    assert!(compared > 0, "no replayed state answered");
    // Every replayed state answered in order: the whole run compared. Otherwise say how much
    // load left uncompared.
    common::load_guard(
        "run_replay: the whole run",
        "states after the first one the replaying controller skipped",
        states - compared,
        0,
    );
}
