//! `funnelrt sweep`: determinism across thread counts, the drawn values, the `[sweep]` checks,
//! the initial tip offset on the drawn plant's constraint manifold, and the files the command
//! line writes.

use std::path::Path;

mod common;

use common::{funnelrt, out_dir, scenario, text};
use funnelrt::coverage::{run_verdict, scenario_coverage};
use funnelrt::sweep::draw::draw;
use funnelrt::sweep::report;
use funnelrt::sweep::stats::{DrawStats, Outcome};
use funnelrt::sweep::{PreparedSweep, SweepSettings, falsified_scenario, run_sweep};
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_controller::run_table::{FeedforwardOptions, table_for_run};
use funnelrt_plant::initial::fivebar_initial;
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::scenario::{InitialState, Scenario, ScenarioError, System};
use funnelrt_shared::sweep::RangeSet;

fn load(name: &str) -> Scenario {
    Scenario::load(scenario(name)).unwrap_or_else(|e| panic!("{e}"))
}

fn settings() -> SweepSettings {
    SweepSettings {
        draws: 8,
        seed: 7,
        controllers: vec![ControllerChoice::FfFb, ControllerChoice::FfLqr],
        ranges: RangeSet::Wide,
        threads: 1,
        progress: false,
        falsify: false,
    }
}

#[test]
fn the_same_seed_gives_a_byte_identical_csv_with_one_and_two_threads() {
    let s = load("b-mismatch.toml");
    let settings = settings();
    let sweep = PreparedSweep::new(&s, &settings).unwrap();
    let one = report::csv(&sweep.run(1).unwrap());
    let two = report::csv(&sweep.run(2).unwrap());
    assert_eq!(one.lines().count(), 1 + 8 * 2, "{one}");
    assert!(one == two, "1 thread:\n{one}\n2 threads:\n{two}");
    // Another seed draws other plants.
    let other = SweepSettings {
        seed: 8,
        ..settings
    };
    assert_ne!(one, report::csv(&run_sweep(&s, &other).unwrap()));
}

#[test]
fn the_drawn_values_lie_inside_the_ranges_and_cover_them() {
    for (name, planar) in [("b-mismatch.toml", true), ("a2-mismatch.toml", false)] {
        let s = load(name);
        for set in [RangeSet::Moderate, RangeSet::Wide] {
            let ranges = s.sweep.as_ref().unwrap().ranges(set).unwrap();
            let draws: Vec<_> = (0..400).map(|i| draw(ranges, 3, i, planar)).collect();
            for (j, p) in ranges.params.iter().enumerate() {
                let rel: Vec<f64> = draws
                    .iter()
                    .map(|d| d.params[j] / p.nominal - 1.0)
                    .collect();
                let (lo, hi) = rel
                    .iter()
                    .fold((f64::MAX, f64::MIN), |(a, b), &x| (a.min(x), b.max(x)));
                assert!(
                    lo >= -p.relative * (1.0 + 1e-12) && hi <= p.relative * (1.0 + 1e-12),
                    "{name} {set:?} {}: [{lo}, {hi}] outside ±{}",
                    p.key,
                    p.relative
                );
                assert!(
                    lo < -0.9 * p.relative && hi > 0.9 * p.relative,
                    "{name} {set:?} {}: [{lo}, {hi}] does not cover ±{}",
                    p.key,
                    p.relative
                );
            }
            let dist = ranges.disturbance.as_ref().unwrap();
            let mut coordinates_seen = Vec::new();
            for d in &draws {
                let f = d.disturbance.unwrap();
                assert!(f.value.abs() <= dist.amplitude, "{f:?}");
                assert!(f.t_start >= dist.t_start[0] && f.t_start <= dist.t_start[1]);
                assert!(dist.coordinates.contains(&f.coordinate));
                if !coordinates_seen.contains(&f.coordinate) {
                    coordinates_seen.push(f.coordinate);
                }
                let r = (d.offset[0].powi(2) + d.offset[1].powi(2)).sqrt();
                assert!(r <= ranges.initial_offset * (1.0 + 1e-12), "{:?}", d.offset);
                assert!(planar || d.offset[1] == 0.0);
                assert!((0.0..=1.0).contains(&d.mismatch));
            }
            assert_eq!(coordinates_seen.len(), dist.coordinates.len());
            let seeds: std::collections::BTreeSet<u64> =
                draws.iter().map(|d| d.noise_seed).collect();
            assert_eq!(seeds.len(), draws.len(), "a fresh noise seed per draw");
        }
    }
}

#[test]
fn a_drawn_tip_offset_starts_the_drawn_plant_on_its_constraints_with_the_tip_in_place() {
    let s = load("b-mismatch.toml");
    let spec = s.sweep.as_ref().unwrap();
    let ranges = spec.ranges(RangeSet::Wide).unwrap();
    for i in 0..20 {
        let d = draw(ranges, 11, i, true);
        let values: Vec<(&str, f64)> = ranges
            .params
            .iter()
            .zip(&d.params)
            .map(|(p, &v)| (p.key.as_str(), v))
            .collect();
        let System::FiveBar { model, plant, rest } = spec.plant_system(&s.system, &values).unwrap()
        else {
            panic!("B is a five-bar")
        };
        let initial = InitialState::TipOffset {
            tip_offset: d.offset,
        };
        let (q, v) = fivebar_initial(&model, &plant, &rest, &initial, None).unwrap();
        let (tip, tip0) = (plant.tip(&q), model.tip(&rest));
        let miss = (tip.x - tip0.x - d.offset[0]).hypot(tip.y - tip0.y - d.offset[1]);
        assert!(miss < 1e-13, "draw {i}: tip {miss} m off");
        let mut g = Vector::<{ funnelrt_shared::model::fivebar::L }>::zeros();
        plant.constraints(&q, &mut g);
        assert!(g.norm() < 1e-13, "draw {i}: |g| = {}", g.norm());
        assert!(v.iter().all(|&x| x == 0.0), "at rest");
    }
}

fn b_with(sweep: &str) -> Result<Scenario, ScenarioError> {
    let text = std::fs::read_to_string(scenario("b-mismatch.toml")).unwrap();
    let cut = text.find("[sweep.moderate]").unwrap();
    let text = format!("{}{sweep}", &text[..cut]);
    Scenario::parse(&text, Path::new("scenarios/b-variant.toml"))
}

#[test]
fn bad_sweep_values_are_refused_naming_the_file_the_field_and_the_range() {
    let ok = "[sweep.moderate]\nparams = { mt = 0.2 }\ndisturbance = { coordinates = [0], amplitude = 0.03, t_start = [0.5, 2.5] }\ninitial_offset = 0.001\n";
    assert!(b_with(ok).is_ok());
    for (section, words) in [
        (
            "[sweep.moderate]\nparams = { mt = 1.5 }\n",
            vec!["sweep.moderate.params.mt", "0 to 1"],
        ),
        (
            "[sweep.wide]\nparams = { mt = 1.0 }\n",
            vec!["sweep.wide.params.mt", "> 0"],
        ),
        (
            "[sweep.moderate]\nparams = { mass = 0.1 }\n",
            vec!["sweep.moderate.params.mass", "not a parameter of [params]"],
        ),
        (
            "[sweep.moderate]\ndisturbance = { coordinates = [5], amplitude = 0.03, t_start = [0.5, 2.5] }\n",
            vec!["sweep.moderate.disturbance.coordinates", "0..n-1"],
        ),
        (
            "[sweep.moderate]\ndisturbance = { coordinates = [0], amplitude = -1.0, t_start = [0.5, 2.5] }\n",
            vec!["sweep.moderate.disturbance.amplitude", ">= 0"],
        ),
        (
            "[sweep.moderate]\ndisturbance = { coordinates = [0], amplitude = 0.03, t_start = [2.5, 0.5] }\n",
            vec![
                "sweep.moderate.disturbance.t_start",
                "t_start[0] <= t_start[1]",
            ],
        ),
        (
            "[sweep.moderate]\ndisturbance = { coordinates = [0], amplitude = 0.03, t_start = [0.5, nan] }\n",
            vec!["sweep.moderate.disturbance.t_start", "finite"],
        ),
        (
            "[sweep.moderate]\ninitial_offset = -0.001\n",
            vec!["sweep.moderate.initial_offset", ">= 0"],
        ),
        ("[sweep]\n", vec!["[sweep.moderate] or [sweep.wide]"]),
        ("[sweep.moderate]\nspread = 1.0\n", vec!["spread"]),
    ] {
        let err = b_with(section).expect_err(section).to_string();
        assert!(err.contains("b-variant.toml"), "{err}");
        for w in words {
            assert!(err.contains(w), "{section}: `{err}` lacks `{w}`");
        }
    }
}

#[test]
fn a_lost_loop_counts_as_warned_only_when_the_warning_came_first() {
    let stats = |lost: Option<f64>, warned: Option<f64>| DrawStats {
        t_lost: lost,
        t_warned: warned,
        samples: 10,
        min_margin: if lost.is_some() { -20.0 } else { 0.5 },
        ..DrawStats::default()
    };
    let o = Outcome::new(stats(Some(1.0), Some(0.5)), None);
    assert!(o.lost && o.warned && !o.held);
    let o = Outcome::new(stats(Some(1.0), Some(1.5)), None);
    assert!(o.lost && !o.warned);
    let o = Outcome::new(stats(None, None), Some(0.3));
    assert!(o.lost && !o.completed && !o.held && o.t_lost == Some(0.3));
    let o = Outcome::new(stats(None, None), None);
    assert!(o.held && !o.lost && !o.warned);
}

#[test]
fn the_command_line_writes_the_csv_the_json_the_plot_and_its_doc_block() {
    let dir = out_dir("sweep-cli");
    let doc = dir.join("robustness.md");
    std::fs::write(&doc, "# Robustness\n\nText of another helper.\n").unwrap();
    let args = [
        "sweep",
        "scenarios/a2-mismatch.toml",
        "--draws",
        "3",
        "--controllers",
        "ff+fb",
        "--threads",
        "2",
        "--out",
        dir.to_str().unwrap(),
        "--doc",
        doc.to_str().unwrap(),
    ];
    for _ in 0..2 {
        let out = funnelrt(&args);
        assert!(out.status.success(), "{}", text(&out.stderr));
    }
    let csv = std::fs::read_to_string(dir.join("sweep.csv")).unwrap();
    assert_eq!(csv.lines().count(), 4, "{csv}");
    assert!(
        csv.starts_with("draw,controller,d,k,m1,m2,dist_coordinate"),
        "{csv}"
    );
    let json = common::json(&dir.join("sweep.json"));
    assert_eq!(json["draws"], 3);
    let ff_fb = &json["controllers"]["ff+fb"];
    for key in [
        "held",
        "held_fraction",
        "min_margin_p05",
        "min_margin_p50",
        "max_e_p95",
        "rms_ufb_p50",
        "lost_without_warning",
    ] {
        assert!(!ff_fb[key].is_null(), "{key} in {json}");
    }
    let svg = std::fs::read_to_string(dir.join("sweep.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("held fraction"));
    let md = std::fs::read_to_string(&doc).unwrap();
    assert!(
        md.starts_with("# Robustness\n\nText of another helper.\n"),
        "{md}"
    );
    let begin = "<!-- BEGIN GENERATED: sweep-a2-mismatch-moderate -->";
    assert_eq!(
        md.matches(begin).count(),
        1,
        "replaced, not appended twice:\n{md}"
    );
    assert!(md.contains("<!-- END GENERATED: sweep-a2-mismatch-moderate -->"));
    assert!(md.contains("| ff+fb |"), "{md}");
    assert!(
        dir.join("robustness/sweep-a2-mismatch-moderate.svg")
            .exists()
    );
}

#[test]
fn a_scenario_without_the_range_set_is_refused_by_name() {
    let out = funnelrt(&["sweep", "scenarios/b-nominal.toml", "--draws", "2"]);
    assert_eq!(out.status.code(), Some(1));
    let err = text(&out.stderr);
    assert!(
        err.contains("b-nominal.toml") && err.contains("[sweep.moderate]"),
        "{err}"
    );
}

#[test]
fn a_draw_of_the_files_own_plant_reproduces_simulate_bit_for_bit() {
    // A2-mismatch has no noise and no disturbance: a range set that sweeps nothing and offsets
    // nothing runs the file's own plant from the file's own initial state.
    let text = std::fs::read_to_string(scenario("a2-mismatch.toml")).unwrap();
    let cut = text.find("[sweep.moderate]").unwrap();
    let text = format!("{}[sweep.moderate]\ninitial_offset = 0.0\n", &text[..cut]);
    let s = Scenario::parse(&text, &scenario("a2-mismatch.toml")).unwrap();
    let settings = SweepSettings {
        draws: 1,
        controllers: vec![ControllerChoice::FfFb, ControllerChoice::FfLqr],
        ranges: RangeSet::Moderate,
        ..settings()
    };
    let result = run_sweep(&s, &settings).unwrap();
    let dir = out_dir("sweep-vs-simulate");
    for row in &result.rows {
        let summary = funnelrt::simulate::simulate_scenario(&s, row.controller, &dir).unwrap();
        let st = &row.outcome.stats;
        assert_eq!(
            (st.max_e, st.min_margin, st.max_u, st.rms_ufb(), st.samples),
            (
                summary.max_e,
                summary.min_margin,
                summary.max_u,
                summary.rms_ufb,
                summary.samples
            ),
            "{}",
            row.controller
        );
        assert_eq!(row.outcome.held, summary.first_exit.is_none());
    }
}

/// The value of `column` in each line of `csv` (header first).
fn csv_column<'a>(csv: &'a str, column: &str) -> Vec<&'a str> {
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let at = header
        .iter()
        .position(|h| *h == column)
        .unwrap_or_else(|| panic!("no column {column} in {header:?}"));
    lines.map(|l| l.split(',').nth(at).unwrap()).collect()
}

#[test]
fn a_falsify_sweep_draws_offsets_noise_and_rates_and_counts_covered_but_failed_from_its_rows() {
    let s = load("b-mismatch.toml");
    let settings = SweepSettings {
        controllers: vec![ControllerChoice::Fb, ControllerChoice::FfFb],
        threads: 2,
        falsify: true,
        ..settings()
    };
    let result = run_sweep(&s, &settings).unwrap();
    let csv = report::csv(&result);
    assert_eq!(csv.lines().count(), 1 + 8 * 2, "{csv}");
    let eps0 = s.funnel.eps0;
    let plain = s.sweep.as_ref().unwrap().ranges(RangeSet::Wide).unwrap();
    let mut beyond_plain = 0;
    for d in &result.draws {
        let f = d.falsified.expect("falsified draw");
        let r = d.offset[0].hypot(d.offset[1]);
        assert!(
            r <= 0.9 * eps0,
            "draw {}: offset {r} beyond 0.9 eps0",
            d.index
        );
        beyond_plain += usize::from(r > plain.initial_offset);
        assert!((0.0..=1e-3).contains(&f.v_std), "{f:?}");
        assert!(
            (50.0..=1000.0).contains(&f.rate_hz) && f.rate_hz.fract() == 0.0,
            "{f:?}"
        );
    }
    assert!(beyond_plain > 0, "no offset beyond the plain sweep's reach");
    let json: serde_json::Value = serde_json::from_str(&report::json(&result)).unwrap();
    assert_eq!(json["falsify"], true);
    let controllers = csv_column(&csv, "controller");
    let held = csv_column(&csv, "held");
    let breaches = csv_column(&csv, "level_breaches");
    let held_levels = csv_column(&csv, "held_levels");
    let covered = csv_column(&csv, "covered");
    for c in ["fb", "ff+fb"] {
        let (mut n_held, mut n_cov, mut n_cbf, mut n_cov_held) = (0, 0, 0, 0);
        for i in (0..controllers.len()).filter(|&i| controllers[i] == c) {
            let levels = held[i] == "true" && breaches[i] == "0";
            assert_eq!(held_levels[i], levels.to_string(), "row {i}");
            assert!(
                matches!(covered[i], "true" | "false"),
                "row {i}: {}",
                covered[i]
            );
            let cov = covered[i] == "true";
            n_held += usize::from(levels);
            n_cov += usize::from(cov);
            n_cbf += usize::from(cov && !levels);
            n_cov_held += usize::from(cov && levels);
        }
        let f = &json["controllers"][c]["falsify"];
        assert_eq!(f["held_levels"], n_held, "{c}: {f}");
        assert_eq!(f["covered"], n_cov, "{c}: {f}");
        assert_eq!(f["covered_but_failed"], n_cbf, "{c}: {f}");
        if n_held > 0 {
            let share = f["covered_share_of_held"].as_f64().unwrap();
            assert!(
                (share - n_cov_held as f64 / n_held as f64).abs() < 1e-12,
                "{c}: {f}"
            );
        }
        // The refusal table counts every run not covered once, by its first failing claim.
        let refused = f["refused_by"].as_array().unwrap();
        let sum = |key: &str| -> u64 { refused.iter().map(|r| r[key].as_u64().unwrap()).sum() };
        assert_eq!(
            sum("all"),
            (n_runs(&controllers, c) - n_cov) as u64,
            "{c}: {f}"
        );
        assert_eq!(sum("held"), (n_held - n_cov_held) as u64, "{c}: {f}");
    }
    // Every draw adds a step or pulse inside the file's falsify_disturbance.
    let added = plain
        .falsify_disturbance
        .as_ref()
        .expect("b-mismatch wide has one");
    for d in &result.draws {
        let a = d.falsified.unwrap().added.expect("an added disturbance");
        let amplitude = added.amplitudes[a.step.coordinate];
        assert!(amplitude > 0.0 && a.step.value.abs() <= amplitude, "{a:?}");
        assert!(
            (added.t_start[0]..=added.t_start[1]).contains(&a.step.t_start),
            "{a:?}"
        );
        if let Some(t_end) = a.t_end {
            let width = t_end - a.step.t_start;
            assert!(
                (added.pulse_width[0] - 1e-12..=added.pulse_width[1] + 1e-12).contains(&width),
                "{a:?}"
            );
        }
    }
    // The counting itself: a covered run that breached a level is covered-but-failed.
    let mut stats = DrawStats {
        samples: 10,
        min_margin: 0.5,
        breaches: 1,
        ..DrawStats::default()
    };
    let mut o = Outcome::new(stats, None);
    o.covered = Some(true);
    assert!(o.held && !o.held_levels() && o.covered_but_failed());
    stats.breaches = 0;
    let mut o = Outcome::new(stats, None);
    o.covered = Some(true);
    assert!(o.held_levels() && !o.covered_but_failed());
}

/// Rows of controller `c` in the CSV's controller column.
fn n_runs(controllers: &[&str], c: &str) -> usize {
    controllers.iter().filter(|&&x| x == c).count()
}

#[test]
fn a_falsify_row_carries_the_verdict_the_certificate_gives_the_draws_own_scenario() {
    // The sweep sets each law and the certificate's nominal side up once per rate and the plant
    // coverage once per draw; the verdict must be the one `funnelrt simulate` computes from
    // scratch for the draw's scenario (scenario_coverage + run_verdict), up to the first
    // sample's check of (I), which only the run knows.
    let s = load("b-mismatch.toml");
    let settings = SweepSettings {
        draws: 6,
        seed: 11,
        controllers: vec![ControllerChoice::Fb, ControllerChoice::FfFb],
        falsify: true,
        ..settings()
    };
    let result = run_sweep(&s, &settings).unwrap();
    let table = table_for_run(&s, &FeedforwardOptions::default()).unwrap();
    let mut judged = 0;
    for row in &result.rows {
        let d = &result.draws[row.draw];
        let drawn = falsified_scenario(&s, &result.ranges, d).unwrap();
        let added: Vec<_> = d.falsified.unwrap().added.unwrap().steps().collect();
        assert!(
            drawn.plant.disturbances.ends_with(&added),
            "draw {}",
            d.index
        );
        let o = &row.outcome;
        if o.refused_by == Some("setup") {
            assert!(
                scenario_coverage(&drawn, &table).is_err(),
                "draw {}: the sweep's setup refused, the certificate's did not",
                d.index
            );
            continue;
        }
        let plant = scenario_coverage(&drawn, &table).unwrap().unwrap();
        let with_ff = row.controller == ControllerChoice::FfFb;
        let verdict = run_verdict(&drawn, &table, &plant, with_ff).unwrap();
        let first = verdict
            .claims
            .iter()
            .find(|c| !c.holds)
            .map(|c| c.hypothesis.split(' ').next().unwrap());
        let label = o.refused_by;
        let context = format!(
            "draw {} {}: row {label:?}, certificate {first:?}",
            d.index, row.controller
        );
        if verdict.covered {
            assert!(matches!(label, None | Some("(I)")), "{context}");
        } else {
            assert_eq!(o.covered, Some(false), "{context}");
            assert!(
                label == Some(first.unwrap_or("plant")) || label == Some("(I)"),
                "{context}"
            );
        }
        assert_eq!(
            o.covered == Some(true),
            verdict.covered && label.is_none(),
            "{context}"
        );
        judged += 1;
    }
    assert!(judged > 0, "no row reached the certificate");
}

/// Draw `index` of the wide falsify sweep of `s` with `seed`, as the sweep runs it (the drawn
/// plant, disturbances, noise, rate and start), without the adaptive bias, whose claim (B)
/// would refuse the run on its own.
fn unbiased_falsified_draw(s: &Scenario, seed: u64, index: usize) -> Scenario {
    let ranges = s.sweep.as_ref().unwrap().ranges(RangeSet::Wide).unwrap();
    let d = funnelrt::sweep::draw::falsified(
        draw(ranges, seed, index, true),
        seed,
        s.funnel.eps0,
        true,
        ranges.falsify_disturbance.as_ref(),
    );
    let mut drawn = falsified_scenario(s, ranges, &d).unwrap();
    drawn.plant.initial = InitialState::TipOffset {
        tip_offset: d.offset,
    };
    drawn.control.adaptive_bias = None;
    drawn
}

/// The regression of a covered-but-failed draw (issue 23): B-mismatch wide falsify seed 1 draw
/// 619, a 15.4 mm start with a distal-link step, was certified covered and the tip left the
/// funnel (min margin -0.30, no level breached): the widened start now makes (I) refuse it.
#[test]
fn a_covered_but_failed_falsify_draw_is_refused_or_holds() {
    let s = load("b-mismatch.toml");
    let drawn = unbiased_falsified_draw(&s, 1, 619);
    let dir = out_dir("sweep-falsify-619");
    let summary =
        funnelrt::simulate::simulate_scenario(&drawn, ControllerChoice::Fb, &dir).unwrap();
    let covered = summary
        .certificate
        .as_ref()
        .and_then(|c| c["covered"].as_bool())
        == Some(true);
    let held = summary.first_exit.is_none() && summary.funnel_breaches == 0;
    assert!(
        !covered || held,
        "covered, but first exit {:?}, {} level breaches",
        summary.first_exit,
        summary.funnel_breaches
    );
    let claims = &summary.certificate.as_ref().unwrap()["run"]["claims"];
    let initial = claims
        .as_array()
        .unwrap()
        .iter()
        .find(|c| c["hypothesis"].as_str().unwrap().starts_with("(I)"))
        .expect("claim (I)");
    assert_eq!(
        initial["holds"], false,
        "the 15 mm start needs widened level funnels: {initial}"
    );
}

/// `(x, y, text)` of every `<text>` element of an SVG written by plotters.
fn svg_texts(svg: &str) -> Vec<(f64, f64, String)> {
    svg.split("<text ")
        .skip(1)
        .filter_map(|t| {
            let tag = format!(" {t}");
            let attr = |name: &str| -> Option<f64> {
                let rest = tag.split(&format!(" {name}=\"")).nth(1)?;
                rest.split('"').next()?.parse().ok()
            };
            let body = t.split_once('>')?.1.split("</text>").next()?.trim();
            Some((attr("x")?, attr("y")?, body.to_string()))
        })
        .collect()
}

/// The points of every `<polyline>` of an SVG.
fn svg_polylines(svg: &str) -> Vec<Vec<(f64, f64)>> {
    svg.split("<polyline ")
        .skip(1)
        .filter_map(|p| {
            let points = p.split("points=\"").nth(1)?.split('"').next()?;
            Some(
                points
                    .split_whitespace()
                    .filter_map(|xy| {
                        let (x, y) = xy.split_once(',')?;
                        Some((x.parse().ok()?, y.parse().ok()?))
                    })
                    .collect(),
            )
        })
        .collect()
}

#[test]
fn the_sweep_plot_keeps_its_legend_beside_the_curves_not_over_them() {
    let dir = out_dir("sweep-legend");
    let out = funnelrt(&[
        "sweep",
        "scenarios/a2-mismatch.toml",
        "--draws",
        "3",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", text(&out.stderr));
    let svg = std::fs::read_to_string(dir.join("sweep.svg")).unwrap();
    let names = ["fb", "ff+fb", "ff+lqr"];
    let labels: Vec<_> = svg_texts(&svg)
        .into_iter()
        .filter(|(_, _, t)| names.contains(&t.as_str()))
        .collect();
    assert_eq!(
        labels.len(),
        2 * names.len(),
        "one entry per controller and panel: {labels:?}"
    );
    // A legend sample is the short horizontal line just left of its label; everything else
    // drawn as a polyline is the plots' content (curves, the margin-0 marker).
    let is_sample = |line: &[(f64, f64)]| {
        line.len() == 2
            && line[0].1 == line[1].1
            && labels
                .iter()
                .any(|&(x, y, _)| (line[1].0 - x).abs() <= 10.0 && (line[0].1 - y).abs() <= 12.0)
    };
    let lines = svg_polylines(&svg);
    let samples = lines.iter().filter(|l| is_sample(l)).count();
    assert_eq!(samples, labels.len(), "a sample line beside each label");
    let content_right = lines
        .iter()
        .filter(|l| !is_sample(l))
        .flat_map(|l| l.iter().map(|p| p.0))
        .fold(f64::NEG_INFINITY, f64::max);
    let legend_left = lines
        .iter()
        .filter(|l| is_sample(l))
        .flat_map(|l| l.iter().map(|p| p.0))
        .fold(f64::INFINITY, f64::min);
    assert!(
        content_right.is_finite() && content_right < legend_left,
        "the legend (from x = {legend_left}) overlaps the curves (up to x = {content_right})"
    );
    let width: f64 = svg
        .split("width=\"")
        .nth(1)
        .and_then(|w| w.split('"').next()?.parse().ok())
        .unwrap();
    for (x, _, t) in &labels {
        // 14 px sans-serif: under 9 px a character.
        assert!(
            x + 9.0 * t.chars().count() as f64 <= width,
            "legend label {t} at x = {x} runs past the picture's width {width}"
        );
    }
}

/// The regression of two covered-but-failed draws of the planned start (§5d of
/// `docs/funnel-feedback.md`): B-mismatch wide falsify seed 2, draws 23 and 187, planned starts
/// 9.9 and 11.0 mm off near ±y at 160 and 125 Hz, were covered under ff+fb and breached the
/// levels (21 and 374 samples; the second left the funnel). The chains of a planned start run
/// on F′ ρ_y, so claim (I) asks the rate to be the lowest admissible one over F′, and refuses
/// both. Since the authority condition of §5d (the plan's drift on the top levels bounded,
/// no input share) neither draw is planned any more (both starts are widened, which (I)
/// refuses as well), so a start that is planned is added: the filed plant without the bias,
/// 10 mm off along +y at rest (planned at F′ = 0.3 at 1 kHz, §5d) at 300 Hz, below the lowest
/// admissible rate over F′ (354 Hz for ff+fb); it must still be planned, so that the rate rule
/// stays exercised (at 250 Hz and below the law no longer plans it: measured, promise6).
#[test]
fn planned_starts_at_a_rate_too_low_for_their_share_are_refused_or_hold() {
    let s = load("b-mismatch.toml");
    let mut slow = s.clone();
    slow.control.adaptive_bias = None;
    slow.control.rate_hz = 300.0;
    slow.plant.initial = InitialState::TipOffset {
        tip_offset: [0.0, 0.01],
    };
    let cases = [
        ("23", unbiased_falsified_draw(&s, 2, 23)),
        ("187", unbiased_falsified_draw(&s, 2, 187)),
        ("10 mm along +y at 300 Hz", slow),
    ];
    let mut planned = Vec::new();
    for (index, drawn) in cases {
        let dir = out_dir(&format!(
            "sweep-falsify-planned-{}",
            index.replace(' ', "-")
        ));
        let summary =
            match funnelrt::simulate::simulate_scenario(&drawn, ControllerChoice::FfFb, &dir) {
                Ok(summary) => summary,
                Err(funnelrt::simulate::SimError::Run { summary, .. }) => *summary,
                Err(e) => panic!("draw {index}: {e}"),
            };
        let certificate = summary.certificate.as_ref().unwrap();
        let initial = &certificate["initial"];
        if initial["plan"].is_object() {
            planned.push(index);
        } else {
            assert!(
                initial["factor"].as_f64() > Some(1.0),
                "draw {index}: neither planned nor widened {initial}"
            );
        }
        let covered = certificate["covered"].as_bool() == Some(true);
        let held = summary.first_exit.is_none() && summary.funnel_breaches == 0;
        assert!(
            !covered || held,
            "draw {index}: covered, but first exit {:?}, {} level breaches",
            summary.first_exit,
            summary.funnel_breaches
        );
        let initial = certificate["run"]["claims"]
            .as_array()
            .unwrap()
            .iter()
            .find(|c| c["hypothesis"].as_str().unwrap().starts_with("(I)"))
            .expect("claim (I)")
            .clone();
        assert_eq!(initial["holds"], false, "draw {index}: {initial}");
    }
    assert!(
        planned.contains(&"10 mm along +y at 300 Hz"),
        "the slow start is not planned: {planned:?}"
    );
}
