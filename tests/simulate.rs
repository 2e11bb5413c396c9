//! `funnelrt simulate` end to end through the library: what a run writes, that a failed run
//! still leaves its recording, and that runs are deterministic.

use std::path::{Path, PathBuf};

use funnelrt::simulate::{SimError, run_and_record, simulate_scenario};
use funnelrt_controller::ControlLaw;
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_plant::{PlantConfig, PlantState, SimulatedPlant};
use funnelrt_shared::scenario::{Scenario, System, rest_output};
use funnelrt_shared::signals::{Command, Measurement};
use funnelrt_shared::time::Nanos;
use funnelrt_shared::timing::Timing;

fn scenario(name: &str) -> Scenario {
    let path = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join(format!("scenarios/{name}.toml"));
    Scenario::load(path).unwrap_or_else(|e| panic!("{e}"))
}

fn out_dir(test: &str) -> PathBuf {
    let dir = PathBuf::from(env!("CARGO_TARGET_TMPDIR")).join(format!("simulate-{test}"));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

fn read_csv(dir: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(dir.join("run.csv")).expect("run.csv exists");
    let mut lines = text.lines();
    let header = lines
        .next()
        .expect("header")
        .split(',')
        .map(str::to_owned)
        .collect::<Vec<_>>();
    let rows = lines
        .map(|l| {
            l.split(',')
                .map(|x| x.parse::<f64>().unwrap_or_else(|e| panic!("{x:?}: {e}")))
                .collect::<Vec<_>>()
        })
        .collect();
    (header, rows)
}

#[test]
fn simulate_writes_the_exact_csv_header_parseable_rows_and_every_summary_field() {
    let s = scenario("b-mismatch");
    let dir = out_dir("fields");
    let summary = simulate_scenario(&s, ControllerChoice::None, &dir).expect("run completes");
    let (header, rows) = read_csv(&dir);
    let mut want = vec!["t".to_owned()];
    for (p, n) in [
        ("q", 5),
        ("v", 5),
        ("u", 2),
        ("uff", 2),
        ("ufb", 2),
        ("y", 2),
        ("yref", 2),
    ] {
        want.extend((1..=n).map(|i| format!("{p}{i}")));
    }
    want.extend(["e_norm".to_owned(), "funnel".to_owned()]);
    assert_eq!(header, want);
    let timing = Timing::of(&s);
    assert_eq!(rows.len(), timing.samples());
    assert_eq!(rows.len(), 3001);
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(row.len(), header.len());
        assert_eq!(
            row[0],
            Nanos(1_000_000 * k as i64).as_secs_f64(),
            "t_k = k T"
        );
        // e_norm is the distance of the true output from the reference.
        let e = ((row[17] - row[19]).powi(2) + (row[18] - row[20]).powi(2)).sqrt();
        assert!((row[21] - e).abs() <= 1e-15, "row {k}");
        assert!((row[22] - s.funnel.radius(row[0])).abs() <= 1e-18);
    }
    // The plant starts 1 mm off the nominal rest tip (tip-offset initial state).
    assert!((rows[0][21] - 1e-3).abs() < 1e-12, "{}", rows[0][21]);

    let json: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    for field in [
        "max_e",
        "rms_e",
        "min_margin",
        "max_u",
        "max_ufb",
        "max_ufb_late",
        "rms_ufb",
        "max_g",
        "max_gv",
        "rate_hz",
        "samples",
        "deadline_misses",
    ] {
        assert!(
            json[field].is_number(),
            "summary.json field {field}: {}",
            json[field]
        );
    }
    assert_eq!(json["scenario"], "B-mismatch");
    assert_eq!(json["controller"], "none");
    assert_eq!(json["samples"], 3001);
    assert_eq!(json["deadline_misses"], 0);
    let max_e = rows.iter().map(|r| r[21]).fold(0.0, f64::max);
    assert_eq!(summary.max_e, max_e);
    assert_eq!(json["max_e"].as_f64().unwrap(), max_e);
    let min_margin = rows
        .iter()
        .map(|r| 1.0 - r[21] / r[22])
        .fold(f64::INFINITY, f64::min);
    assert!((summary.min_margin - min_margin).abs() < 1e-12);
    assert!(summary.max_g < 1e-10 && summary.max_gv < 1e-10);
    assert!(dir.join("plot.svg").exists());
}

/// A law that commands NaN from `t_bad` on.
struct FailsAt {
    t_bad: f64,
}

impl ControlLaw<5, 2> for FailsAt {
    fn step(&mut self, meas: &Measurement<5, 2>, out: &mut Command<2>) {
        *out = Command::default();
        if meas.t.as_secs_f64() >= self.t_bad {
            out.u[0] = f64::NAN;
        }
    }
}

#[test]
fn a_run_that_fails_midway_still_leaves_its_recording() {
    let s = scenario("b-mismatch");
    let System::FiveBar { model, plant, rest } = &s.system else {
        panic!("five-bar scenario")
    };
    let (q, v) = fivebar_initial(model, plant, rest, &s.plant.initial, None).unwrap();
    let mut plant = SimulatedPlant::new(
        *plant,
        &PlantConfig::from_spec(&s.plant),
        PlantState {
            t: Timing::of(&s).t0,
            q,
            v,
        },
    )
    .unwrap();
    let reference = s.reference(rest_output(model, rest));
    let dir = out_dir("fails");
    let err = run_and_record(
        &s,
        &mut plant,
        &mut FailsAt { t_bad: 0.5 },
        &reference,
        "fails-at-0.5",
        &dir,
    )
    .expect_err("a NaN input must stop the run");
    let SimError::Run { t, summary, .. } = &err else {
        panic!("expected a run error, got {err}")
    };
    assert!((t - 0.5).abs() < 1e-12, "failed at {t}");
    assert!(!summary.completed);
    let (_, rows) = read_csv(&dir);
    // Samples 0..=500: the last row holds the offending command.
    assert_eq!(rows.len(), 501);
    assert!(rows[500][11].is_nan() && rows[499][11] == 0.0);
    let json = std::fs::read_to_string(dir.join("summary.json")).unwrap();
    assert!(json.contains("non-finite input"), "{json}");
}

#[test]
fn two_runs_of_a_noisy_scenario_give_byte_identical_recordings() {
    let s = scenario("b-mismatch");
    let (a, b) = (out_dir("det-a"), out_dir("det-b"));
    simulate_scenario(&s, ControllerChoice::None, &a).unwrap();
    simulate_scenario(&s, ControllerChoice::None, &b).unwrap();
    let ra = std::fs::read(a.join("run.csv")).unwrap();
    let rb = std::fs::read(b.join("run.csv")).unwrap();
    assert!(ra == rb, "run.csv differs between identical runs");
}

#[test]
fn a_feedforward_initial_state_from_a_missing_table_file_is_refused_clearly() {
    let s = scenario("b-nominal");
    let opts = funnelrt_controller::run_table::FeedforwardOptions {
        table: Some(std::path::PathBuf::from("/nonexistent/b.fft")),
        ..Default::default()
    };
    let err = funnelrt::simulate::simulate_scenario_with(
        &s,
        ControllerChoice::None,
        &opts,
        &out_dir("noff"),
    )
    .unwrap_err();
    assert!(err.to_string().contains("/nonexistent/b.fft"), "{err}");
}

#[test]
fn the_car_at_rest_stays_at_rest_without_input() {
    let s = scenario("a1");
    let dir = out_dir("car");
    simulate_scenario(&s, ControllerChoice::None, &dir).unwrap();
    let (_, rows) = read_csv(&dir);
    assert!(rows.iter().all(|r| r[1..5].iter().all(|&x| x == 0.0)));
}
