//! The files of a sweep: `sweep.csv` (one row per draw × controller), `sweep.json` (per
//! controller: held count and fraction, quantiles, lost loops) and the sweep's generated block
//! of `docs/robustness.md`.
//!
//! Numbers are written with Rust's `Display` for f64 (the shortest decimal that reads back to
//! the same bits), so equal results give byte-identical files.

use std::fmt::Write as _;
use std::io;
use std::path::Path;

use funnelrt_controller::choice::ControllerChoice;
use funnelrt_shared::sweep::SweepRanges;
use serde_json::json;

use super::stats::LOST_FACTOR;
use super::{Row, SweepResult};

/// The CSV header: `draw, controller`, the drawn values, the figures.
pub fn header(ranges: &SweepRanges) -> String {
    let mut h = String::from("draw,controller");
    for p in &ranges.params {
        write!(h, ",{}", p.key).expect("write to String");
    }
    h.push_str(
        ",dist_coordinate,dist_value,dist_t_start,offset_x,offset_y,noise_seed,mismatch,\
         max_e,min_margin,rms_ufb,max_u,held,lost,warned,completed,t_lost,t_warned",
    );
    h
}

/// The columns a falsification sweep appends to each CSV line.
pub const FALSIFY_COLUMNS: &str = ",rate_hz,v_std,added_coordinate,added_value,added_t_start,\
     added_t_end,level_breaches,held_levels,covered,refused_by";

fn opt(x: Option<f64>) -> String {
    x.map(|v| v.to_string()).unwrap_or_default()
}

/// `sweep.csv`: the header and one line per row, in draw order.
pub fn csv(result: &SweepResult) -> String {
    let mut s = header(&result.ranges);
    if result.falsify {
        s.push_str(FALSIFY_COLUMNS);
    }
    s.push('\n');
    for row in &result.rows {
        let d = &result.draws[row.draw];
        let o = &row.outcome;
        write!(s, "{},{}", d.index, row.controller).expect("write to String");
        for v in &d.params {
            write!(s, ",{v}").expect("write to String");
        }
        let (coord, value, t_start) = match d.disturbance {
            Some(x) => (
                x.coordinate.to_string(),
                x.value.to_string(),
                x.t_start.to_string(),
            ),
            None => Default::default(),
        };
        write!(
            s,
            ",{coord},{value},{t_start},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            d.offset[0],
            d.offset[1],
            d.noise_seed,
            d.mismatch,
            o.stats.max_e,
            o.stats.min_margin,
            o.stats.rms_ufb(),
            o.stats.max_u,
            o.held,
            o.lost,
            o.warned,
            o.completed,
            opt(o.t_lost),
            opt(o.stats.t_warned),
        )
        .expect("write to String");
        if let Some(f) = d.falsified {
            let covered = o.covered.map(|c| c.to_string()).unwrap_or_default();
            let (coord, value, t_start, t_end) = match f.added {
                Some(a) => (
                    a.step.coordinate.to_string(),
                    a.step.value.to_string(),
                    a.step.t_start.to_string(),
                    opt(a.t_end),
                ),
                None => Default::default(),
            };
            write!(
                s,
                ",{},{},{coord},{value},{t_start},{t_end},{},{},{covered},{}",
                f.rate_hz,
                f.v_std,
                o.stats.breaches,
                o.held_levels(),
                o.refused_by.unwrap_or_default()
            )
            .expect("write to String");
        }
        s.push('\n');
    }
    s
}

/// The `p`-quantile (nearest rank) of `values`, NaN counted as `nan_as`.
pub fn quantile(values: impl Iterator<Item = f64>, p: f64, nan_as: f64) -> f64 {
    let mut v: Vec<f64> = values
        .map(|x| if x.is_nan() { nan_as } else { x })
        .collect();
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let rank = ((p * v.len() as f64).ceil() as usize).clamp(1, v.len());
    v[rank - 1]
}

/// The per-controller figures of `sweep.json`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ControllerSummary {
    /// The controller.
    pub controller: ControllerChoice,
    /// Runs.
    pub runs: usize,
    /// Runs that held the funnel.
    pub held: usize,
    /// Runs that completed.
    pub completed: usize,
    /// Runs with a lost loop.
    pub lost: usize,
    /// Lost runs without a warning status first.
    pub lost_without_warning: usize,
    /// 5 % quantile of min_margin (NaN as −∞).
    pub min_margin_p05: f64,
    /// Median of min_margin.
    pub min_margin_p50: f64,
    /// 95 % quantile of max ‖e‖ (m, NaN as +∞).
    pub max_e_p95: f64,
    /// Median of RMS ‖u_fb‖.
    pub rms_ufb_p50: f64,
    /// Falsification sweep, funnel controllers: the certificate's counts.
    pub falsify: Option<FalsifyCounts>,
}

/// What a falsification sweep reports per funnel controller.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FalsifyCounts {
    /// Runs that held the funnel and every level (`funnel_breaches` = 0).
    pub held_levels: usize,
    /// Runs the certificate said covered.
    pub covered: usize,
    /// Covered runs that did not hold the funnel and every level: must be 0.
    pub covered_but_failed: usize,
    /// Covered runs among those that held the funnel and every level.
    pub covered_held: usize,
}

impl FalsifyCounts {
    /// Covered share of the runs that held the funnel and every level (NaN when none held):
    /// how conservative the certificate is.
    pub fn covered_share_of_held(&self) -> f64 {
        if self.held_levels == 0 {
            f64::NAN
        } else {
            self.covered_held as f64 / self.held_levels as f64
        }
    }
}

impl ControllerSummary {
    /// Held fraction in [0, 1].
    pub fn held_fraction(&self) -> f64 {
        self.held as f64 / self.runs.max(1) as f64
    }
}

fn rows_of(result: &SweepResult, c: ControllerChoice) -> impl Iterator<Item = &Row> + Clone {
    result.rows.iter().filter(move |r| r.controller == c)
}

/// The figures of every controller, in the sweep's order.
pub fn summaries(result: &SweepResult) -> Vec<ControllerSummary> {
    result
        .controllers
        .iter()
        .map(|&c| {
            let rows = rows_of(result, c);
            let count = |f: fn(&Row) -> bool| rows.clone().filter(|r| f(r)).count();
            ControllerSummary {
                controller: c,
                runs: rows.clone().count(),
                held: count(|r| r.outcome.held),
                completed: count(|r| r.outcome.completed),
                lost: count(|r| r.outcome.lost),
                lost_without_warning: count(|r| r.outcome.lost && !r.outcome.warned),
                min_margin_p05: quantile(
                    rows.clone().map(|r| r.outcome.stats.min_margin),
                    0.05,
                    f64::NEG_INFINITY,
                ),
                min_margin_p50: quantile(
                    rows.clone().map(|r| r.outcome.stats.min_margin),
                    0.5,
                    f64::NEG_INFINITY,
                ),
                max_e_p95: quantile(
                    rows.clone().map(|r| r.outcome.stats.max_e),
                    0.95,
                    f64::INFINITY,
                ),
                rms_ufb_p50: quantile(
                    rows.clone().map(|r| r.outcome.stats.rms_ufb()),
                    0.5,
                    f64::INFINITY,
                ),
                falsify: rows
                    .clone()
                    .any(|r| r.outcome.covered.is_some())
                    .then(|| FalsifyCounts {
                        held_levels: count(|r| r.outcome.held_levels()),
                        covered: count(|r| r.outcome.covered == Some(true)),
                        covered_but_failed: count(|r| r.outcome.covered_but_failed()),
                        covered_held: count(|r| {
                            r.outcome.covered == Some(true) && r.outcome.held_levels()
                        }),
                    }),
            }
        })
        .collect()
}

/// Per funnel controller of a falsification sweep: how often each claim was the first to refuse
/// a run (`refused_by`), over the runs that held the funnel and every level and over all runs,
/// most refusals of held runs first (ties by label).
pub fn refusals(result: &SweepResult, c: ControllerChoice) -> Vec<(&'static str, usize, usize)> {
    let mut counts: std::collections::BTreeMap<&'static str, (usize, usize)> = Default::default();
    for r in rows_of(result, c) {
        if let Some(by) = r.outcome.refused_by {
            let entry = counts.entry(by).or_default();
            entry.0 += usize::from(r.outcome.held_levels());
            entry.1 += 1;
        }
    }
    let mut v: Vec<(&'static str, usize, usize)> =
        counts.into_iter().map(|(k, (h, a))| (k, h, a)).collect();
    v.sort_by(|a, b| b.1.cmp(&a.1).then(b.2.cmp(&a.2)).then(a.0.cmp(b.0)));
    v
}

/// `sweep.json`: `{"scenario", "draws", "seed", "ranges", "controllers": {"<name>": {"held",
/// "held_fraction", "min_margin_p05", "min_margin_p50", "max_e_p95", "rms_ufb_p50", "runs",
/// "completed", "lost", "lost_without_warning"}}, "falsify"}`, and in a falsification sweep per
/// funnel controller `"falsify": {"held_levels", "covered", "covered_but_failed",
/// "covered_share_of_held", "refused_by": [{"claim", "held", "all"}]}` ([`refusals`]);
/// non-finite numbers as `null`.
pub fn json(result: &SweepResult) -> String {
    let controllers: serde_json::Map<String, serde_json::Value> = summaries(result)
        .iter()
        .map(|s| {
            (s.controller.name().to_owned(), {
                let mut entry = json!({
                    "held": s.held,
                    "held_fraction": s.held_fraction(),
                    "min_margin_p05": s.min_margin_p05,
                    "min_margin_p50": s.min_margin_p50,
                    "max_e_p95": s.max_e_p95,
                    "rms_ufb_p50": s.rms_ufb_p50,
                    "runs": s.runs,
                    "completed": s.completed,
                    "lost": s.lost,
                    "lost_without_warning": s.lost_without_warning,
                });
                if let Some(f) = s.falsify {
                    entry["falsify"] = json!({
                        "held_levels": f.held_levels,
                        "covered": f.covered,
                        "covered_but_failed": f.covered_but_failed,
                        "covered_share_of_held": f.covered_share_of_held(),
                        "refused_by": refusals(result, s.controller)
                            .iter()
                            .map(|(by, held, all)| json!({"claim": by, "held": held, "all": all}))
                            .collect::<Vec<_>>(),
                    });
                }
                entry
            })
        })
        .collect();
    let mut text = serde_json::to_string_pretty(&json!({
        "scenario": result.scenario,
        "draws": result.draws.len(),
        "seed": result.seed,
        "ranges": result.set.name(),
        "falsify": result.falsify,
        "controllers": controllers,
    }))
    .expect("plain data");
    text.push('\n');
    text
}

/// The block's name: `sweep-<scenario name, lower case>-<range set>`, with `-falsify` for a
/// falsification sweep.
pub fn block_name(result: &SweepResult) -> String {
    format!(
        "sweep-{}-{}{}",
        result.scenario.to_lowercase(),
        result.set.name(),
        if result.falsify { "-falsify" } else { "" }
    )
}

fn percent(x: f64) -> String {
    format!("{:.1} %", 100.0 * x)
}

fn num(x: f64) -> String {
    if x.is_finite() && x.abs() >= 1e3 {
        format!("{x:.2e}")
    } else if x.is_finite() {
        format!("{x:.3}")
    } else {
        "lost".into()
    }
}

/// The ranges in words.
fn ranges_text(r: &SweepRanges, planar: bool) -> String {
    let mut parts: Vec<String> = r
        .params
        .iter()
        .map(|p| format!("{} ±{:.0} %", p.key, 100.0 * p.relative))
        .collect();
    if let Some(d) = &r.disturbance {
        parts.push(format!(
            "a constant force on one of the coordinates {:?} (0-based) up to ±{} (N·m or N) switched on in [{}, {}] s",
            d.coordinates, d.amplitude, d.t_start[0], d.t_start[1]
        ));
    }
    parts.push(if planar {
        format!(
            "initial tip offset up to {} mm in any direction",
            1e3 * r.initial_offset
        )
    } else {
        format!("initial car offset up to ±{} m", r.initial_offset)
    });
    parts.push("a fresh noise seed per draw".into());
    parts.join(", ")
}

/// Which third of its range a drawn parameter lies in (0, 1, 2).
fn third(value: f64, nominal: f64, relative: f64) -> usize {
    if relative == 0.0 {
        return 1;
    }
    let x = (value / nominal - 1.0) / relative; // in [−1, 1]
    if x < -1.0 / 3.0 {
        0
    } else if x > 1.0 / 3.0 {
        2
    } else {
        1
    }
}

/// The Markdown of the sweep's block (without the markers): the command, the ranges and the
/// summary per controller, where the failures lie (by third of each range; the span of the
/// failing draws), the lost loops, the worst failing draws, the plot.
pub fn markdown(result: &SweepResult, plot: Option<&str>) -> String {
    let mut s = String::new();
    let w = &mut s;
    let keys: Vec<&str> = result
        .ranges
        .params
        .iter()
        .map(|p| p.key.as_str())
        .collect();
    summary_section(w, result);
    falsify_section(w, result);
    if !keys.is_empty() {
        held_by_third(w, result, &keys);
    }
    lost_loops(w, result);
    if !keys.is_empty() {
        failure_span(w, result);
    }
    worst_draws(w, result, &keys);
    if let Some(plot) = plot {
        writeln!(
            w,
            "\n![held fraction against the mismatch and min margins, {} {}]({plot})",
            result.scenario,
            result.set.name()
        )
        .unwrap();
    }
    s
}

/// A falsification sweep's counts per funnel controller and its covered-but-failed draws.
fn falsify_section(w: &mut String, result: &SweepResult) {
    if !result.falsify {
        return;
    }
    let added = match &result.ranges.falsify_disturbance {
        Some(d) => format!(
            ", a step or pulse (width {}–{} s) on one coordinate drawn among those with a \
             positive amplitude {:?} (N·m or N, per coordinate) switched on in [{}, {}] s",
            d.pulse_width[0], d.pulse_width[1], d.amplitudes, d.t_start[0], d.t_start[1]
        ),
        None => String::new(),
    };
    writeln!(
        w,
        "\nFalsification: initial offset inside {} ε0, velocity noise up to {:e}, rate {}–{} Hz \
         (R10 grid){added} drawn per draw; covered = the run certificate's verdict.\n\n\
         | controller | held funnel and levels | covered | covered but failed | covered share of held |\n|---|---|---|---|---|",
        super::draw::OFFSET_SHARE,
        super::draw::MAX_V_STD,
        super::draw::RATE_GRID_HZ[0],
        super::draw::RATE_GRID_HZ[super::draw::RATE_GRID_HZ.len() - 1]
    )
    .unwrap();
    for c in summaries(result) {
        if let Some(f) = c.falsify {
            writeln!(
                w,
                "| {} | {} | {} | {} | {} |",
                c.controller,
                f.held_levels,
                f.covered,
                f.covered_but_failed,
                percent(f.covered_share_of_held())
            )
            .unwrap();
        }
    }
    writeln!(
        w,
        "\nThe claim that refused each run not covered (the first that fails, in the order of the \
         certificate), runs that held the funnel and every level / all runs:\n\n\
         | controller | claim | held runs refused | all runs refused |\n|---|---|---|---|"
    )
    .unwrap();
    for &c in &result.controllers {
        for (by, held, all) in refusals(result, c) {
            writeln!(w, "| {c} | {by} | {held} | {all} |").unwrap();
        }
    }
    let failed: Vec<&Row> = result
        .rows
        .iter()
        .filter(|r| r.outcome.covered_but_failed())
        .take(10)
        .collect();
    for r in failed {
        let d = &result.draws[r.draw];
        writeln!(
            w,
            "- covered but failed: {} draw {}, offset ({:.4}, {:.4}) m, min margin {}, level \
             breaches {}",
            r.controller,
            d.index,
            d.offset[0],
            d.offset[1],
            num(r.outcome.stats.min_margin),
            r.outcome.stats.breaches
        )
        .unwrap();
    }
}

/// The heading, the command, the ranges, one summary row per controller and the winner.
fn summary_section(w: &mut String, result: &SweepResult) {
    let names: Vec<&str> = result.controllers.iter().map(|c| c.name()).collect();
    let planar = result.planar;
    writeln!(
        w,
        "### {}, {} ranges: {} draws\n",
        result.scenario,
        result.set.name(),
        result.draws.len()
    )
    .unwrap();
    writeln!(
        w,
        "Command: `funnelrt sweep {} --ranges {} --draws {} --seed {} --controllers {}{} --doc <this file>`\n",
        result.file.display(),
        result.set.name(),
        result.draws.len(),
        result.seed,
        names.join(","),
        if result.falsify { " --falsify" } else { "" },
    )
    .unwrap();
    let redrawn = if result.falsify {
        " (a falsification sweep redraws the initial offset, see below)"
    } else {
        ""
    };
    writeln!(
        w,
        "Ranges: {}{redrawn}.\n",
        ranges_text(&result.ranges, planar)
    )
    .unwrap();
    writeln!(
        w,
        "| controller | held | held fraction | lost | lost without warning | min margin p05 | min margin p50 | max ‖e‖ p95 (m) | RMS ‖u_fb‖ p50 |\n|---|---|---|---|---|---|---|---|---|"
    )
    .unwrap();
    let sums = summaries(result);
    for c in &sums {
        writeln!(
            w,
            "| {} | {}/{} | {} | {} | {} | {} | {} | {:.2e} | {:.2e} |",
            c.controller,
            c.held,
            c.runs,
            percent(c.held_fraction()),
            c.lost,
            c.lost_without_warning,
            num(c.min_margin_p05),
            num(c.min_margin_p50),
            c.max_e_p95,
            c.rms_ufb_p50,
        )
        .unwrap();
    }
    if let Some(best) = sums.iter().max_by(|a, b| {
        a.held
            .cmp(&b.held)
            .then(a.min_margin_p05.total_cmp(&b.min_margin_p05))
    }) {
        writeln!(
            w,
            "\nMost draws held: {} ({}; ties broken by the 5 % quantile of the min margin).",
            best.controller,
            percent(best.held_fraction())
        )
        .unwrap();
    }
}

/// Held fraction per third of each parameter's range (low / middle / high).
fn held_by_third(w: &mut String, result: &SweepResult, keys: &[&str]) {
    writeln!(
        w,
        "\nHeld fraction by third of each parameter's range (low / middle / high):\n"
    )
    .unwrap();
    writeln!(w, "| controller | {} |", keys.join(" | ")).unwrap();
    writeln!(w, "|---|{}", "---|".repeat(keys.len())).unwrap();
    for &c in &result.controllers {
        let cells: Vec<String> = result
            .ranges
            .params
            .iter()
            .enumerate()
            .map(|(i, p)| {
                (0..3)
                    .map(|t| {
                        let (mut n, mut h) = (0usize, 0usize);
                        for r in rows_of(result, c) {
                            let v = result.draws[r.draw].params[i];
                            if third(v, p.nominal, p.relative) == t {
                                n += 1;
                                h += usize::from(r.outcome.held);
                            }
                        }
                        if n == 0 {
                            "–".to_owned()
                        } else {
                            format!("{:.0}", 100.0 * h as f64 / n as f64)
                        }
                    })
                    .collect::<Vec<_>>()
                    .join(" / ")
            })
            .collect();
        writeln!(w, "| {c} | {} |", cells.join(" | ")).unwrap();
    }
}

/// Lost loops per controller and whether, and how long before, the law warned.
fn lost_loops(w: &mut String, result: &SweepResult) {
    writeln!(w, "\nLost loops (‖e‖ beyond {LOST_FACTOR} times the funnel, or the plant failed) and the law's warning first:\n").unwrap();
    for &c in &result.controllers {
        let lost: Vec<&Row> = rows_of(result, c).filter(|r| r.outcome.lost).collect();
        let leads = lost
            .iter()
            .filter(|r| r.outcome.warned)
            .filter_map(|r| Some(r.outcome.t_lost? - r.outcome.stats.t_warned?));
        let warned = leads.clone().count();
        let lead = if warned > 0 {
            format!(
                ", the warning {:.3} s before the loss (median)",
                quantile(leads, 0.5, f64::INFINITY)
            )
        } else {
            String::new()
        };
        writeln!(
            w,
            "- {c}: {} lost, {warned} of them warned first{lead}; {} runs did not complete.",
            lost.len(),
            rows_of(result, c).filter(|r| !r.outcome.completed).count(),
        )
        .unwrap();
    }
}

/// The span of each drawn parameter over the draws that did not hold, per controller.
fn failure_span(w: &mut String, result: &SweepResult) {
    writeln!(
        w,
        "\nSpan of the drawn parameters over the draws that did not hold (deviation from nominal):\n"
    )
    .unwrap();
    for &c in &result.controllers {
        let failed: Vec<usize> = rows_of(result, c)
            .filter(|r| !r.outcome.held)
            .map(|r| r.draw)
            .collect();
        if failed.is_empty() {
            writeln!(w, "- {c}: every draw held.").unwrap();
            continue;
        }
        let spans: Vec<String> = result
            .ranges
            .params
            .iter()
            .enumerate()
            .map(|(i, p)| {
                let dev = failed
                    .iter()
                    .map(|&d| 100.0 * (result.draws[d].params[i] / p.nominal - 1.0));
                let (lo, hi) = dev.fold((f64::INFINITY, f64::NEG_INFINITY), |(a, b), x| {
                    (a.min(x), b.max(x))
                });
                format!("{} [{lo:+.0}, {hi:+.0}] %", p.key)
            })
            .collect();
        writeln!(w, "- {c} ({} draws): {}.", failed.len(), spans.join(", ")).unwrap();
    }
}

/// The worst failing draws, [`MAX_LISTED`] per controller by min margin.
fn worst_draws(w: &mut String, result: &SweepResult, keys: &[&str]) {
    let mut failing: Vec<&Row> = result.rows.iter().filter(|r| !r.outcome.held).collect();
    failing.sort_by(|a, b| {
        let key = |r: &Row| {
            let m = r.outcome.stats.min_margin;
            if m.is_nan() { f64::NEG_INFINITY } else { m }
        };
        result
            .controllers
            .iter()
            .position(|&c| c == a.controller)
            .cmp(&result.controllers.iter().position(|&c| c == b.controller))
            .then(key(a).total_cmp(&key(b)))
            .then(a.draw.cmp(&b.draw))
    });
    if !failing.is_empty() {
        writeln!(
            w,
            "\nDraws that did not hold (worst {MAX_LISTED} per controller by min margin):\n"
        )
        .unwrap();
        writeln!(
            w,
            "| controller | draw | {} | force | t_start (s) | offset (mm) | min margin | lost | warned |",
            keys.join(" | ")
        )
        .unwrap();
        writeln!(
            w,
            "|---|---|{}---|---|---|---|---|---|",
            "---|".repeat(keys.len())
        )
        .unwrap();
        for &c in &result.controllers {
            for r in failing
                .iter()
                .filter(|r| r.controller == c)
                .take(MAX_LISTED)
            {
                let d = &result.draws[r.draw];
                let params: Vec<String> = d
                    .params
                    .iter()
                    .zip(&result.ranges.params)
                    .map(|(v, p)| format!("{:+.0} %", 100.0 * (v / p.nominal - 1.0)))
                    .collect();
                let (force, t_start) = d
                    .disturbance
                    .map(|x| {
                        (
                            format!("{:+.4} on q{}", x.value, x.coordinate + 1),
                            format!("{:.2}", x.t_start),
                        )
                    })
                    .unwrap_or_default();
                writeln!(
                    w,
                    "| {c} | {} | {} | {force} | {t_start} | ({:+.2}, {:+.2}) | {} | {} | {} |",
                    d.index,
                    params.join(" | "),
                    1e3 * d.offset[0],
                    1e3 * d.offset[1],
                    num(r.outcome.stats.min_margin),
                    if r.outcome.lost { "yes" } else { "no" },
                    if r.outcome.warned { "yes" } else { "no" },
                )
                .unwrap();
            }
        }
    }
}

/// Failing draws listed per controller in the block.
const MAX_LISTED: usize = 8;

/// Replaces the block `name` in `text` (markers included) with `body`, or appends it; other
/// text is left as it is.
pub fn replace_block(text: &str, name: &str, body: &str) -> String {
    let begin = format!("<!-- BEGIN GENERATED: {name} -->");
    let end = format!("<!-- END GENERATED: {name} -->");
    let block = format!("{begin}\n{}{end}", body);
    match (text.find(&begin), text.find(&end)) {
        (Some(b), Some(e)) if e > b => {
            format!("{}{block}{}", &text[..b], &text[e + end.len()..])
        }
        _ => {
            let mut out = text.to_owned();
            if !out.is_empty() && !out.ends_with("\n\n") {
                out.push_str(if out.ends_with('\n') { "\n" } else { "\n\n" });
            }
            out.push_str(&block);
            out.push('\n');
            out
        }
    }
}

/// The header of a new `docs/robustness.md`.
const NEW_DOC: &str = "# Robustness\n\nHow often each controller holds the funnel when the plant differs from the \
controller's model, and what it costs. The blocks between `BEGIN GENERATED` and `END GENERATED` \
markers are written by commands (`funnelrt sweep ... --doc docs/robustness.md`); edit the text \
around them only.\n";

/// Writes the sweep's block into `doc` (created with a short header if missing) and copies the
/// plot `svg` to `<doc dir>/robustness/<block name>.svg`, linked from the block.
pub fn write_doc_block(result: &SweepResult, doc: &Path, svg: &Path) -> io::Result<()> {
    let name = block_name(result);
    let dir = doc.parent().unwrap_or(Path::new(""));
    let plot_rel = format!("robustness/{name}.svg");
    std::fs::create_dir_all(dir.join("robustness"))?;
    std::fs::copy(svg, dir.join(&plot_rel))?;
    let text = match std::fs::read_to_string(doc) {
        Ok(t) => t,
        Err(e) if e.kind() == io::ErrorKind::NotFound => NEW_DOC.to_owned(),
        Err(e) => return Err(e),
    };
    let body = markdown(result, Some(&plot_rel));
    std::fs::write(doc, replace_block(&text, &name, &body))
}
