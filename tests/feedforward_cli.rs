//! The `funnelrt feedforward` command line and the table file as `simulate --table` sees it:
//! outputs, the final line, and the refusal of foreign, truncated or corrupt tables.

use std::path::PathBuf;

mod common;

use common::{funnelrt, text};

fn dir(test: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("ff-cli-{test}"));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn help_explains_the_outputs_and_the_boundary_conditions() {
    let out = funnelrt(&["feedforward", "--help"]);
    assert!(out.status.success());
    let help = text(&out.stdout);
    for word in [
        "--out",
        "--csv",
        "--boundary",
        "--tol",
        "pre-actuation",
        "eta_ref",
    ] {
        assert!(help.contains(word), "help lacks {word}:\n{help}");
    }
}

#[test]
fn the_command_writes_table_plot_and_csv_and_reports_residual_nodes_and_time() {
    let d = dir("a2");
    let table = d.join("a2.fft");
    let csv = d.join("a2.csv");
    let out = funnelrt(&[
        "feedforward",
        "scenarios/a2.toml",
        "--out",
        table.to_str().unwrap(),
        "--csv",
        csv.to_str().unwrap(),
    ]);
    let stdout = text(&out.stdout);
    assert!(out.status.success(), "{stdout}{}", text(&out.stderr));
    for word in [
        "bvp-lobatto3a",
        "stable-inversion",
        "residual",
        "nodes",
        "solved in",
    ] {
        assert!(stdout.contains(word), "final line lacks {word}: {stdout}");
    }
    assert!(table.exists() && d.join("a2.svg").exists());
    let header = std::fs::read_to_string(&csv).unwrap();
    assert!(
        header.starts_with("t,yref1,dyref1,ddyref1,uff1,q1,q2,v1,v2,eta1,eta2\n"),
        "{}",
        &header[..80]
    );
    // The table replays on its scenario.
    let sim = funnelrt(&[
        "simulate",
        "scenarios/a2.toml",
        "--controller",
        "ff",
        "--table",
        table.to_str().unwrap(),
        "--out",
        d.join("run").to_str().unwrap(),
    ]);
    assert!(sim.status.success(), "{}", text(&sim.stderr));
}

#[test]
fn simulate_refuses_a_table_of_another_model_or_a_damaged_table_with_exit_code_1() {
    let d = dir("refuse");
    let table = d.join("a2.fft");
    assert!(
        funnelrt(&[
            "feedforward",
            "scenarios/a2.toml",
            "--out",
            table.to_str().unwrap()
        ])
        .status
        .success()
    );
    let simulate = |scenario: &str, file: &PathBuf| {
        funnelrt(&[
            "simulate",
            scenario,
            "--controller",
            "ff",
            "--table",
            file.to_str().unwrap(),
            "--out",
            d.join("run").to_str().unwrap(),
        ])
    };
    // A2's table on B: another model.
    let out = simulate("scenarios/b-nominal.toml", &table);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("model = car"),
        "{}",
        text(&out.stderr)
    );
    // A2's table on A1: same model kind, other parameters (kappa).
    let out = simulate("scenarios/a1.toml", &table);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("parameter hash"),
        "{}",
        text(&out.stderr)
    );
    // Truncated.
    let bytes = std::fs::read(&table).unwrap();
    let cut = d.join("cut.fft");
    std::fs::write(&cut, &bytes[..bytes.len() / 2]).unwrap();
    let out = simulate("scenarios/a2.toml", &cut);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("truncated"),
        "{}",
        text(&out.stderr)
    );
    // One flipped bit in the data.
    let mut flipped = bytes.clone();
    let k = flipped.len() - 100;
    flipped[k] ^= 0x04;
    let bad = d.join("bad.fft");
    std::fs::write(&bad, &flipped).unwrap();
    let out = simulate("scenarios/a2.toml", &bad);
    assert_eq!(out.status.code(), Some(1));
    assert!(
        text(&out.stderr).contains("corrupt"),
        "{}",
        text(&out.stderr)
    );
}
