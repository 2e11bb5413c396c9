//! `funnelrt results` and `funnelrt rate-sweep`: the three-way comparison of
//! `docs/benchmark-systems.md` (every scenario × {ff, fb, ff+fb}, and the ff+lqr baseline of
//! `docs/lqr.md`) written as a Markdown table with the plots beside it, and the control-rate
//! sweep that finds the lowest rate at which the feedback still holds the
//! funnel. Both only run [`simulate_scenario`] and read its [`Summary`]: every figure is
//! measured by the same recording as a single `funnelrt simulate`.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::Context as _;
use funnelrt_shared::scenario::Scenario;

use crate::record::Summary;
use crate::simulate::{SimError, simulate_scenario};
use funnelrt_controller::choice::ControllerChoice;

/// The scenarios of the comparison, in table order (file stems under `scenarios/`).
pub const SCENARIOS: [&str; 5] = ["a1", "a2", "a2-mismatch", "b-nominal", "b-mismatch"];
/// The controllers of the comparison.
pub const CONTROLLERS: [ControllerChoice; 4] = [
    ControllerChoice::Ff,
    ControllerChoice::Fb,
    ControllerChoice::FfFb,
    ControllerChoice::FfLqr,
];

/// One run of the comparison or the sweep: its summary, or why it could not be set up.
#[derive(Debug)]
pub struct Outcome {
    /// Scenario name.
    pub scenario: String,
    /// Controller.
    pub controller: ControllerChoice,
    /// Control rate (Hz).
    pub rate_hz: f64,
    /// The summary (also of a run that failed midway), or the setup error.
    pub result: Result<Summary, String>,
}

impl Outcome {
    /// True when the run completed with the true error inside the funnel throughout and the
    /// law never measured any of its own levels on or outside its funnel.
    pub fn holds_funnel(&self) -> bool {
        matches!(&self.result, Ok(s) if s.completed && s.min_margin > 0.0 && s.first_breach.is_none())
    }
}

/// One in-process run of `scenario` with `choice` into `dir`: its summary, also of a run that
/// failed midway, or why it could not be set up.
pub fn run_outcome(scenario: &Scenario, choice: ControllerChoice, dir: &Path) -> Outcome {
    let result = match simulate_scenario(scenario, choice, dir) {
        Ok(s) => Ok(s),
        Err(SimError::Run { summary, .. }) => Ok(*summary),
        Err(e) => Err(e.to_string()),
    };
    Outcome {
        scenario: scenario.name.clone(),
        controller: choice,
        rate_hz: scenario.control.rate_hz,
        result,
    }
}

fn e(x: f64) -> String {
    if x.is_finite() {
        format!("{x:.3e}")
    } else {
        format!("{x}")
    }
}

fn row(o: &Outcome, plot: Option<&str>) -> String {
    match &o.result {
        Ok(s) => format!(
            "| {} | {} | {} | {} | {:+.3} | {} | {} | {} | {} | {} | {} | {:.0} | {} | {} / {} | {} | {} |{}\n",
            o.scenario,
            o.controller,
            e(s.max_e),
            e(s.rms_e),
            s.min_margin,
            e(s.max_u),
            e(s.max_ufb),
            e(s.max_ufb_late),
            e(s.rms_ufb),
            e(s.max_g),
            e(s.max_gv),
            s.rate_hz,
            s.deadline_misses,
            s.gain_saturations,
            s.funnel_breaches,
            s.first_exit.map_or("–".to_owned(), |t| format!("{t:.3}")),
            s.first_breach.map_or("–".to_owned(), |b| format!(
                "t = {:.3} s, {} ({:.2})",
                b.t, b.level, b.value
            )),
            plot.map(|p| format!(" [plot]({p}) |")).unwrap_or_default(),
        ),
        Err(msg) => format!(
            "| {} | {} | setup failed: {msg} |\n",
            o.scenario, o.controller
        ),
    }
}

const HEADER: &str = "| scenario | controller | max ‖e‖ (m) | RMS ‖e‖ (m) | min margin | max ‖u‖ | \
max ‖u_fb‖ | max ‖u_fb‖ t>0.2 s | RMS ‖u_fb‖ | max ‖g‖ (m) | max ‖Gv‖ (m/s) | rate (Hz) | \
deadline misses | saturated / breach steps | first exit of ‖e‖ (s) | first breach of a level |";

/// Runs every scenario of `scenario_dir` × {ff, fb, ff+fb} into `work/<scenario>-<controller>`,
/// copies each plot to `out/results/<scenario>-<controller>.svg` and writes `out/results.md`.
/// The B-mismatch rate sweep over `sweep_rates` is appended.
pub fn write_results(
    scenario_dir: &Path,
    out: &Path,
    work: &Path,
    sweep_rates: &[f64],
) -> anyhow::Result<Vec<Outcome>> {
    let plots = out.join("results");
    std::fs::create_dir_all(&plots).with_context(|| format!("creating {}", plots.display()))?;
    let mut outcomes = Vec::new();
    let mut table = format!("{HEADER} plot |\n|{}\n", "---|".repeat(17));
    for name in SCENARIOS {
        let scenario = Scenario::load(scenario_dir.join(format!("{name}.toml")))?;
        for choice in CONTROLLERS {
            let dir = work.join(format!("{name}-{choice}"));
            let o = run_outcome(&scenario, choice, &dir);
            let plot = format!("results/{name}-{choice}.svg");
            let copied = std::fs::copy(dir.join("plot.svg"), out.join(&plot)).is_ok();
            table.push_str(&row(&o, copied.then_some(plot.as_str())));
            eprintln!("{}", row(&o, None).trim_end());
            outcomes.push(o);
        }
    }
    let sweep = rate_sweep(
        &scenario_dir.join("b-mismatch.toml"),
        sweep_rates,
        &work.join("sweep"),
    )?;
    let mut doc = String::new();
    writeln!(
        doc,
        "# Results: feedforward, funnel feedback, both, and the ff+lqr baseline on the five scenarios\n\n\
         Generated by `funnelrt results` (this file and `results/*.svg`; rerun it to refresh).\n\
         Every figure is measured from the TRUE plant state of one in-process `funnelrt simulate`\n\
         run (the `summary.json` of `docs/benchmark-systems.md`); the control laws are derived in\n\
         `docs/funnel-feedback.md` (the LQR baseline in `docs/lqr.md`), the feedforward in\n\
         `docs/feedforward.md`. Inputs in N (A) or N·m (B).\n\
         Deadline misses are 0 by construction in-process (no wall clock). The last columns count the\n\
         control steps in which the law reported `GAIN_SATURATED` (a level beyond its gain's linear\n\
         point or cap) and `FUNNEL_BREACH` (|e_k| ≥ 1 measured on one of its funnel variables), and\n\
         the first such breach (time, level, |e|); \"first exit\" is the first time the TRUE error was on\n\
         or outside the funnel. A run holds the funnel when the true error stays\n\
         inside it AND no level of the law is ever breached.\n\n\
         ## The comparison at the scenario rates\n\n{table}"
    )?;
    writeln!(
        doc,
        "\n## Control-rate sweep on B-mismatch\n\n\
         `funnelrt rate-sweep scenarios/b-mismatch.toml` (same figures; the gains of the scenario\n\
         file at every rate):\n\n{}",
        sweep_table(&sweep)
    )?;
    writeln!(
        doc,
        "{}\nThe lowest admissible rate computed at setup from the sampled-data criterion is in\n\
         the certificate of every run (`summary.json`, key `certificate`); the criterion and what\n\
         breaks below it are in `docs/funnel-feedback.md` §6.",
        sweep_summary(&sweep)
    )?;
    std::fs::write(out.join("results.md"), doc)
        .with_context(|| format!("writing {}", out.join("results.md").display()))?;
    outcomes.extend(sweep);
    Ok(outcomes)
}

/// fb and ff+fb on `scenario_file` at each of `rates` (Hz), into `work/<rate>-<controller>`.
pub fn rate_sweep(
    scenario_file: &Path,
    rates: &[f64],
    work: &Path,
) -> anyhow::Result<Vec<Outcome>> {
    let base = Scenario::load(scenario_file)?;
    let mut out = Vec::new();
    for &rate in rates {
        let mut s = base.clone();
        s.control.rate_hz = rate;
        for choice in [ControllerChoice::Fb, ControllerChoice::FfFb] {
            let o = run_outcome(&s, choice, &work.join(format!("{rate}-{choice}")));
            eprintln!("{}", sweep_row(&o).trim_end());
            out.push(o);
        }
    }
    Ok(out)
}

/// The sweep as a Markdown table: the comparison's columns and, per row, whether its rate is
/// one the setup certificate covers.
pub fn sweep_table(outcomes: &[Outcome]) -> String {
    let mut t = format!("{HEADER} {ADMISSIBLE_HEADER} |\n|{}\n", "---|".repeat(17));
    for o in outcomes {
        t.push_str(&sweep_row(o));
    }
    t
}

/// The sweep's last column.
const ADMISSIBLE_HEADER: &str = "rate vs the certificate's lowest admissible rate";

/// One row of the sweep: [`row`] and whether the row's rate is at or above the lowest
/// admissible rate of the run's certificate. A run below it still passed setup (the sampled
/// criterion refuses only rates at which the top level cannot contract at all, T ω k ≥ 1.5),
/// but ran without the certificate's guarantee; a row saying so keeps the refusals' "lowest
/// admissible rate" from reading as if every row above them were certified.
fn sweep_row(o: &Outcome) -> String {
    let lowest = |s: &Summary| {
        let sampled = &s.certificate.as_ref()?["sampled"];
        Some((
            sampled["lowest_admissible_rate_hz"].as_f64()?,
            sampled["rate_slack_hz"].as_f64()? >= 0.0,
        ))
    };
    let verdict = match &o.result {
        Ok(s) => match lowest(s) {
            Some((hz, true)) => format!("covered (lowest admissible {hz:.1} Hz)"),
            Some((hz, false)) => {
                format!("BELOW the lowest admissible {hz:.1} Hz: ran uncertified")
            }
            None => "no certificate (the law has none)".to_owned(),
        },
        Err(_) => "refused at setup".to_owned(),
    };
    format!("{} {verdict} |\n", row(o, None).trim_end())
}

/// One sentence per controller: the lowest rate of the sweep at or above which every run held
/// the funnel, and the lowest rate its certificate covers.
pub fn sweep_summary(outcomes: &[Outcome]) -> String {
    let mut s = String::new();
    for choice in [ControllerChoice::Fb, ControllerChoice::FfFb] {
        let mut runs: Vec<&Outcome> = outcomes.iter().filter(|o| o.controller == choice).collect();
        runs.sort_by(|a, b| b.rate_hz.total_cmp(&a.rate_hz));
        let lowest = runs
            .iter()
            .take_while(|o| o.holds_funnel())
            .last()
            .map(|o| o.rate_hz);
        let first_fail = runs.iter().find(|o| !o.holds_funnel()).map(|o| o.rate_hz);
        let admissible = runs.iter().find_map(|o| {
            let s = o.result.as_ref().ok()?;
            s.certificate.as_ref()?["sampled"]["lowest_admissible_rate_hz"].as_f64()
        });
        let _ = writeln!(
            s,
            "- `{choice}`: holds the funnel down to {} Hz{}{}.",
            lowest.map_or("no rate of the sweep".into(), |r| format!("{r:.0}")),
            first_fail.map_or(String::new(), |r| format!(" (first failure at {r:.0} Hz)")),
            admissible.map_or(String::new(), |hz| format!(
                "; its certificate covers {hz:.1} Hz and above, rows below ran uncertified"
            ))
        );
    }
    s
}

/// The default rates of the sweep (Hz), from the default 1 kHz down.
pub fn default_sweep_rates() -> Vec<f64> {
    vec![
        1000.0, 500.0, 200.0, 100.0, 80.0, 70.0, 60.0, 50.0, 45.0, 40.0, 35.0, 30.0, 25.0,
    ]
}
