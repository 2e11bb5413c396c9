//! `funnelrt run`: the two-process real-time run. Solves the feedforward table once (when the
//! law or the plant's initial state needs it) and writes it into the output directory, starts
//! this executable's `controller` subcommand pinned to core 0 and its `plant` subcommand pinned
//! to core 1 (`funnelrt_controller::cli`, `funnelrt_plant_process::cli`), both with `--table` and
//! service names of their own, waits for the horizon, and turns their logs into the same
//! `run.csv`, `summary.json` and `plot.svg` as `simulate` (via [`crate::record`] and
//! [`crate::plot`]) plus `timing.json`.
//!
//! Each process is a subcommand with its own `--help` and exit code, so `cargo run` (which
//! builds only `funnelrt`) is enough to start a run.

pub mod external_plant;
pub mod hosts;
pub mod parent_death;
pub mod suspended;
pub mod timing;
pub mod two_hosts;
pub mod watch;

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::Arc;

use funnelrt_controller::choice::ControllerChoice;
use funnelrt_controller::funnel::coverage::PlantCoverage;
use funnelrt_controller::run_table::{FeedforwardOptions, table_for_run};
use funnelrt_plant_process::{PlantLog, PlantRecord, read_plant_csv};
use funnelrt_shared::funnel::ExponentialFunnel;
use funnelrt_shared::model::{Model, Vector};
use funnelrt_shared::msg::PlantStatus;
use funnelrt_shared::realtime::{self, WaitMode};
use funnelrt_shared::reference::Reference;
use funnelrt_shared::scenario::{Scenario, rest_output};
use funnelrt_shared::signals::ControlStatus;
use funnelrt_shared::table::FeedforwardTable;
use funnelrt_shared::time::Nanos;
use funnelrt_shared::with_system;

use crate::plot;
use crate::record::{Recording, RunMeta, Sample, Summary};
use external_plant::{PlantLaunch, PlantSelection};
use timing::TimingReport;

/// Settings of a real-time run.
#[derive(Clone, Debug, PartialEq)]
pub struct RunSettings {
    /// Scenario file.
    pub scenario: PathBuf,
    /// Controller.
    pub controller: ControllerChoice,
    /// Output directory.
    pub out: PathBuf,
    /// Feedforward table file to use instead of solving one (checked against the scenario).
    pub table: Option<PathBuf>,
    /// The controller's `--stale-grace-periods` [default: the controller's].
    pub stale_grace_periods: Option<u32>,
    /// The controller's `--stale-periods` [default: the controller's].
    pub stale_periods: Option<u32>,
    /// Do not start a plant; wait for one that speaks `docs/protocol.md`.
    pub external_plant: bool,
    /// Which plant runs behind the controller.
    pub plant: PlantSelection,
    /// Our plant process runs in lock-step (`funnelrt plant --lock-step`): each state is
    /// published once the previous one was answered, so the run equals `funnelrt simulate`.
    pub lock_step: bool,
    /// Wait mode of both processes.
    pub wait: WaitMode,
    /// The controller's hybrid spin before each deadline (µs; None: its default).
    pub spin_us: Option<f64>,
    /// The plant's hybrid spin before each of its waits (µs; None: its default).
    pub plant_spin_us: Option<f64>,
    /// The plant's input phase (fraction of the period; None: 0.25, or 0.5 on two hosts).
    pub input_phase: Option<f64>,
    /// Keep both processes SCHED_OTHER.
    pub no_rt: bool,
    /// Service prefix [default: `funnelrt/run<pid>`].
    pub services: Option<String>,
    /// Cores of the controller and the plant.
    pub cores: (usize, usize),
    /// When one process dies, keep the other running (for a restarted peer) instead of
    /// ending it after [`watch::GRACE_PERIODS`].
    pub wait_for_restart: bool,
    /// Run the controller and the plant on two test hosts joined by the zenoh bridge
    /// ([`two_hosts`]), with these faults injected.
    pub two_hosts: Option<two_hosts::TwoHosts>,
}

/// What a real-time run produced.
#[derive(Clone, Debug, PartialEq)]
pub struct RunOutcome {
    /// The figures of `docs/benchmark-systems.md`, from the plant's true state.
    pub summary: Summary,
    /// Timing of the loop.
    pub timing: TimingReport,
    /// The controller's end report.
    pub controller: serde_json::Value,
    /// Where everything was written.
    pub out: PathBuf,
}

/// The file in the output directory that holds the run's feedforward table.
pub const TABLE_FILE: &str = "feedforward.fft";

/// The run's table file and table and, for a funnel law on a non-minimum-phase scenario, the
/// plant coverage estimated along its reference.
type SolvedTable = (
    Option<PathBuf>,
    Option<Arc<FeedforwardTable>>,
    Option<PlantCoverage>,
);

/// Solves the run's feedforward table, once, when the law or the plant's initial state needs
/// it, and writes it to `out/feedforward.fft` for both processes (`None` when neither needs
/// it); for fb and ff+fb it also estimates the plant coverage and says it.
fn solve_table_once(
    scenario: &Scenario,
    settings: &RunSettings,
    out: &Path,
) -> anyhow::Result<SolvedTable> {
    let plant_needs = !settings.external_plant
        && scenario.plant.initial == funnelrt_shared::scenario::InitialState::Feedforward;
    if !(settings.controller.needs_table() || plant_needs) {
        if let Some(table) = &settings.table {
            // Checked though unused: a table given is a table meant to be used.
            funnelrt_shared::table::FeedforwardTable::read_for_scenario(table, scenario)?;
        }
        return Ok((None, None, None));
    }
    let started = std::time::Instant::now();
    let options = FeedforwardOptions {
        table: settings.table.clone(),
        ..FeedforwardOptions::default()
    };
    let table = table_for_run(scenario, &options)?;
    let path = out.join(TABLE_FILE);
    table.write(&path)?;
    eprintln!(
        "funnelrt run: {} the feedforward table once ({} rows, {:.2} s), passed to both \
         processes as {}",
        if settings.table.is_some() {
            "read"
        } else {
            "solved"
        },
        table.len(),
        started.elapsed().as_secs_f64(),
        path.display()
    );
    let funnel = matches!(
        settings.controller,
        ControllerChoice::Fb | ControllerChoice::FfFb
    );
    let coverage = if funnel {
        crate::coverage::scenario_coverage(scenario, &table)?
    } else {
        None
    };
    if let Some(c) = &coverage {
        eprintln!("funnelrt run: {}", crate::coverage::describe(c));
    }
    Ok((Some(path), Some(table), coverage))
}

/// A command that starts this executable's `role` subcommand (`controller` or `plant`): the
/// launcher needs no other binary, so `cargo run` (which builds only this one) is enough.
fn process_command(role: &str) -> anyhow::Result<Command> {
    let exe = std::env::current_exe()
        .map_err(|e| anyhow::anyhow!("cannot find the running executable: {e}"))?;
    let mut cmd = Command::new(exe);
    cmd.arg(role);
    Ok(cmd)
}

fn spawn(mut cmd: Command, what: &str) -> anyhow::Result<Child> {
    parent_death::die_with_launcher(&mut cmd);
    cmd.stdin(Stdio::null())
        .spawn()
        .map_err(|e| anyhow::anyhow!("cannot start the {what} process: {e}"))
}

fn terminate(child: &Child) {
    // SAFETY: plain syscall on the pid of a child we started.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
}

/// Creates the output directory and removes what an earlier run left in it.
fn clear_outputs(out: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(out).map_err(|e| output_dir_error(out, &e))?;
    // A directory this user may not write is said now, not when the first log is written.
    let probe = out.join(".funnelrt-write-probe");
    std::fs::write(&probe, b"").map_err(|e| output_dir_error(out, &e))?;
    let _ = std::fs::remove_file(&probe);
    for stale in [
        "run.csv",
        "summary.json",
        "plot.svg",
        "timing.json",
        "plant.csv",
        "plant.json",
        "controller.csv",
        "controller.json",
        TABLE_FILE,
    ] {
        let _ = std::fs::remove_file(out.join(stale));
    }
    Ok(())
}

/// The refusal of an output directory that cannot be created or written, in words.
fn output_dir_error(out: &Path, e: &std::io::Error) -> anyhow::Error {
    let why = match e.kind() {
        std::io::ErrorKind::PermissionDenied => {
            "this user may not write there (a clone owned by another user, e.g. root?)"
        }
        _ => "it cannot be created or written",
    };
    anyhow::anyhow!(
        "output directory {}: {why} ({e}); choose one with --out DIR",
        out.display()
    )
}

/// Starts the controller process and, unless the plant is external, the plant process, with
/// the same scenario, services, output directory, waiting, scheduling and table.
fn start_processes(
    settings: &RunSettings,
    scenario: &Scenario,
    prefix: &str,
    table: Option<&Path>,
    mut two: Option<&mut two_hosts::Running>,
) -> anyhow::Result<(Child, Option<Child>)> {
    let common = |cmd: &mut Command, core: usize| {
        cmd.arg(&settings.scenario)
            .args(["--services", prefix])
            .arg("--out")
            .arg(&settings.out)
            .args(["--core", &core.to_string()])
            .args(["--wait", &settings.wait.to_string()]);
        if settings.no_rt {
            cmd.arg("--no-rt");
        }
        if let Some(table) = table {
            cmd.arg("--table").arg(table);
        }
    };
    let mut ctrl_cmd = process_command("controller")?;
    common(&mut ctrl_cmd, settings.cores.0);
    ctrl_cmd.args(["--controller", settings.controller.name()]);
    if let Some(spin) = settings.spin_us {
        ctrl_cmd.args(["--spin-us", &spin.to_string()]);
    }
    if let Some(grace) = settings.stale_grace_periods {
        ctrl_cmd.args(["--stale-grace-periods", &grace.to_string()]);
    }
    if let Some(periods) = settings.stale_periods {
        ctrl_cmd.args(["--stale-periods", &periods.to_string()]);
    }
    let controller = match two.as_deref_mut() {
        Some(t) => t.spawn(hosts::Side::Controller, ctrl_cmd, "controller")?,
        None => spawn(ctrl_cmd, "controller")?,
    };
    let plant = if settings.external_plant {
        eprintln!(
            "funnelrt run: waiting for an external plant on service prefix `{prefix}` \
             (docs/protocol.md), e.g.\n  {}",
            external_plant::external_plant_hint(scenario, &settings.scenario, prefix)
        );
        None
    } else {
        let mut ours = process_command("plant")?;
        common(&mut ours, settings.cores.1);
        let launch = PlantLaunch {
            scenario_path: &settings.scenario,
            scenario,
            prefix,
            out: &settings.out,
            core: settings.cores.1,
            no_rt: settings.no_rt,
            table,
        };
        if let Some(phase) = settings.input_phase {
            ours.args(["--input-phase", &phase.to_string()]);
        } else if two.is_some() {
            // The input's way across the link: half a period instead of a quarter.
            ours.args(["--input-phase", "0.5"]);
        }
        if let Some(spin) = settings.plant_spin_us {
            ours.args(["--spin-us", &spin.to_string()]);
        }
        if settings.lock_step {
            ours.arg("--lock-step");
        }
        let cmd = external_plant::plant_command(&settings.plant, &launch, ours)
            .inspect_err(|_| terminate(&controller))?;
        Some(match two {
            Some(t) => t
                .spawn(hosts::Side::Plant, cmd, "plant")
                .inspect_err(|_| terminate(&controller))?,
            None => external_plant::start(cmd)?,
        })
    };
    Ok((controller, plant))
}

/// Runs the scenario in real time and writes the recording; see the module docs.
pub fn run(settings: &RunSettings) -> anyhow::Result<RunOutcome> {
    let scenario = Scenario::load(&settings.scenario)?;
    if !settings.external_plant {
        external_plant::check_selection(&settings.plant, &scenario, &settings.scenario)?;
    }
    if settings.lock_step
        && (settings.external_plant
            || matches!(
                settings.plant,
                PlantSelection::Python | PlantSelection::Mujoco
            ))
    {
        anyhow::bail!(
            "--lock-step runs our plant process in lock-step; it does not apply to \
             --external-plant, --plant python or --plant mujoco"
        );
    }
    let out = &settings.out;
    clear_outputs(out)?;
    let prefix = settings
        .services
        .clone()
        .unwrap_or_else(|| format!("funnelrt/run{}", std::process::id()));
    realtime::install_termination_handler().map_err(|e| anyhow::anyhow!(e))?;
    eprintln!(
        "funnelrt run: service prefix `{prefix}`; watch it with\n  funnelrt monitor --services {prefix}"
    );
    let (table, solved, coverage) = solve_table_once(&scenario, settings, out)?;
    let mut two = match settings.two_hosts {
        Some(t) => Some(two_hosts::Running::start(
            t,
            &prefix,
            out,
            settings.no_rt,
            &process_command,
        )?),
        None => None,
    };
    let (mut controller, mut plant) =
        start_processes(settings, &scenario, &prefix, table.as_deref(), two.as_mut())?;

    let mut tick = || two.as_mut().map_or(Ok(None), two_hosts::Running::tick);
    let ended = supervise(
        &mut controller,
        &mut plant,
        &scenario,
        &prefix,
        settings,
        &mut tick,
    );
    let link = two.map(|t| t.finish(out));
    let ended = ended?;
    if settings.external_plant {
        wait_for_external_plant_files(out);
    }
    // A controller that was killed wrote no report: the run is still recorded from the logs
    // that survive (and its end says why it failed).
    let controller_json: serde_json::Value = std::fs::read_to_string(out.join("controller.json"))
        .ok()
        .and_then(|t| serde_json::from_str(&t).ok())
        .unwrap_or_else(|| {
            eprintln!(
                "funnelrt run: no controller.json in {} (the controller ended before writing it); \
                 recording from the logs that exist",
                out.display()
            );
            serde_json::Value::Null
        });
    let meta = RunMeta {
        scenario: scenario.name.clone(),
        controller: settings.controller.name().to_owned(),
        rate_hz: scenario.control.rate_hz,
    };
    let mut timing = timing::timing_report(out, Nanos::from_secs_f64(scenario.control_period()).0)?;
    timing.two_hosts = link;
    let mut summary = with_system!(&scenario.system, |model, _, rest| record_run(
        &scenario,
        model,
        rest,
        out,
        &meta,
        timing.deadline_misses
    )?);
    // The law's setup certificate (from the controller) and the plant coverage, as simulate.
    summary.certificate = controller_json
        .get("certificate")
        .filter(|c| !c.is_null())
        .cloned();
    if let Some(t) = &solved
        && matches!(
            settings.controller,
            ControllerChoice::Fb | ControllerChoice::FfFb
        )
    {
        let minimum_phase = crate::coverage::minimum_phase_verdict(&scenario, t);
        let with_ff = matches!(settings.controller, ControllerChoice::FfFb);
        let verdicts = (coverage.as_ref(), minimum_phase.as_ref());
        crate::coverage::certify(
            &scenario,
            t,
            verdicts,
            with_ff,
            &mut summary,
            "funnelrt run",
        );
    }
    summary.funnel_suspended =
        suspended::suspended_intervals(&out.join("controller.csv"), &scenario.funnel);
    for s in &summary.funnel_suspended {
        eprintln!(
            "funnelrt run: the prescribed funnel was suspended from t = {:.3} s to {:.3} s \
             (re-opened to {:.1} times its radius after a gap, docs/faults.md)",
            s.from_s, s.to_s, s.opened_by
        );
    }
    summary.write_file(out)?;
    if let Some(error) = ended.failure(out) {
        summary.completed = false;
        summary.error = Some(error);
        summary.write_file(out)?;
    }
    let mut timing_text = serde_json::to_string_pretty(&timing)?;
    timing_text.push('\n');
    std::fs::write(out.join("timing.json"), timing_text)?;
    Ok(RunOutcome {
        summary,
        timing,
        controller: controller_json,
        out: out.clone(),
    })
}

/// How the two children ended, as [`supervise`] saw it.
struct Ended {
    controller: Option<ExitStatus>,
    plant: Option<ExitStatus>,
    /// The launcher terminated the children (a signal, its time bound, or a death's grace).
    signalled: bool,
    /// The first child death while the other ran: what it was, and when the survivor is due.
    death: Option<(String, Nanos)>,
}

impl Ended {
    /// Why the run did not complete, or None when both children exited successfully by
    /// themselves; the processes' reports in `out` it points to are the ones that exist (a
    /// killed process writes none).
    fn failure(&self, out: &Path) -> Option<String> {
        let ctrl_ok = self.controller.is_some_and(|s| s.success());
        let plant_ok = self.plant.is_none_or(|s| s.success());
        if ctrl_ok && plant_ok && !self.signalled {
            return None;
        }
        let reports: Vec<&str> = ["controller.json", "plant.json"]
            .into_iter()
            .filter(|f| out.join(f).exists())
            .collect();
        let see = if reports.is_empty() {
            " (neither process wrote its report)".to_owned()
        } else {
            format!(" (see {})", reports.join(", "))
        };
        Some(if let Some((cause, _)) = &self.death {
            format!("{cause}{see}")
        } else if self.signalled {
            "stopped by a signal or the launcher's time bound".into()
        } else {
            let cause = |s: Option<ExitStatus>| s.map_or("did not end".into(), watch::exit_cause);
            format!(
                "the controller {}, the plant {}{see}",
                cause(self.controller),
                cause(self.plant)
            )
        })
    }
}

/// Waits for the children while watching the telemetry: a child that dies while the other
/// runs, or with `--two-hosts` a bridge that ends outside the fault schedule, is named at once
/// and the survivors ended after the grace (unless waiting for a restart); a signal or the
/// time bound ends both.
fn supervise(
    controller: &mut Child,
    plant: &mut Option<Child>,
    scenario: &Scenario,
    prefix: &str,
    settings: &RunSettings,
    tick: &mut dyn FnMut() -> anyhow::Result<Option<(&'static str, ExitStatus)>>,
) -> anyhow::Result<Ended> {
    // Bounded wait: the controller ends itself after the horizon (or its own limits); this
    // bound only catches a hung child.
    let horizon = scenario.horizon[1] - scenario.horizon[0];
    let give_up = realtime::now() + Nanos::from_secs_f64(horizon + 90.0);
    let mut ended = Ended {
        controller: None,
        plant: None,
        signalled: false,
        death: None,
    };
    let mut watch = match settings.two_hosts {
        Some(_) => watch::Watch::of_progress(two_hosts::progress_file(&settings.out)),
        None => watch::Watch::new(prefix),
    };
    let grace = Nanos::from_secs_f64(scenario.control_period()).times(watch::GRACE_PERIODS);
    while ended.controller.is_none() || (plant.is_some() && ended.plant.is_none()) {
        watch.poll();
        let bridge_died = tick();
        if let Err(e) = bridge_died {
            terminate(controller);
            if let Some(p) = plant.as_ref() {
                terminate(p);
            }
            let _ = controller.wait();
            if let Some(p) = plant.as_mut() {
                let _ = p.wait();
            }
            return Err(e);
        }
        // One child (or, with --two-hosts, a bridge) died while the other runs: say so now,
        // end the survivor after the grace.
        let died = match (ended.controller, ended.plant) {
            (Some(s), None) if !s.success() && plant.is_some() => Some(("controller", s)),
            (None, Some(s)) if !s.success() => Some(("plant", s)),
            _ => None,
        }
        .or(bridge_died.ok().flatten());
        if let (None, Some((role, status)), false) = (&ended.death, died, ended.signalled) {
            let cause = watch.death(role, status);
            eprintln!("funnelrt run: {cause}");
            ended.death = Some((cause, realtime::now() + grace));
        }
        let survivor_due = ended
            .death
            .as_ref()
            .is_some_and(|(_, at)| !settings.wait_for_restart && realtime::now() > *at);
        let stop = realtime::termination_requested() || realtime::now() > give_up;
        if (survivor_due || stop) && !ended.signalled {
            terminate(controller);
            if let Some(p) = plant.as_ref() {
                terminate(p);
            }
            ended.signalled = true;
        }
        if ended.controller.is_none() {
            ended.controller = controller.try_wait()?;
        }
        if let Some(p) = plant.as_mut()
            && ended.plant.is_none()
        {
            ended.plant = p.try_wait()?;
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    Ok(ended)
}

/// An external plant writes its plant.csv/plant.json after its last state: gives it a moment
/// (bounded, 10 s) before recording.
fn wait_for_external_plant_files(out: &Path) {
    let until = realtime::now() + Nanos::from_secs_f64(10.0);
    while !out.join("plant.json").exists() && realtime::now() < until {
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
}

/// Writes `run.csv`, `summary.json` and `plot.svg` from the plant's log (true state) — or,
/// with an external plant that leaves none, from the controller's log (measured state; then
/// g and G v are not known and reported as NaN).
fn record_run<Mo, const N: usize, const L: usize, const M: usize>(
    scenario: &Scenario,
    model: &Mo,
    rest: &Vector<N>,
    out: &Path,
    meta: &RunMeta,
    deadline_misses: u64,
) -> anyhow::Result<Summary>
where
    Mo: Model<N, L, M>,
{
    let reference = scenario.reference(rest_output(model, rest));
    let mut marks = plot::Marks {
        suspended: suspended::suspended_intervals(&out.join("controller.csv"), &scenario.funnel)
            .iter()
            .map(|s| (s.from_s, s.to_s))
            .collect(),
        ..plot::Marks::default()
    };
    let rec = match std::fs::File::open(out.join("plant.csv")) {
        Ok(file) => {
            let log = read_plant_csv::<N, M>(std::io::BufReader::new(file))?;
            eprintln!("funnelrt run: run.csv from plant.csv (the plant's true state)");
            marks.stale = plant_log_intervals(&log, scenario.control_period(), |r| {
                r.command.status.contains(ControlStatus::STALE_MEASUREMENT)
            });
            marks.safe_input = plant_log_intervals(&log, scenario.control_period(), |r| {
                r.status.contains(PlantStatus::SAFE_INPUT)
            });
            recording_from_plant(&log, &reference, &scenario.funnel)
        }
        Err(_) => {
            eprintln!(
                "funnelrt run: no plant.csv; run.csv from controller.csv (the states the \
                 controller measured, not the plant's true state; g and G v unknown)"
            );
            recording_from_controller::<N, M>(out, &reference, &scenario.funnel).map_err(|e| {
                anyhow::anyhow!("neither plant.csv nor a readable controller.csv to record: {e}")
            })?
        }
    };
    let summary = rec.summary(meta, deadline_misses);
    rec.write_csv_file(out)?;
    summary.write_file(out)?;
    plot::write_svg(&rec, meta, &marks, &out.join("plot.svg"))?;
    Ok(summary)
}

/// The intervals (s, plant time) of the plant log's periods with `flag`, for the plot's
/// shading; each period holds `period` s.
fn plant_log_intervals<const N: usize, const M: usize>(
    log: &PlantLog<N, M>,
    period: f64,
    flag: impl Fn(&PlantRecord<N, M>) -> bool,
) -> Vec<(f64, f64)> {
    let rows = log.rows();
    let t: Vec<f64> = rows.iter().map(|r| r.t.as_secs_f64()).collect();
    plot::flagged_intervals(&t, |i| flag(&rows[i]), period)
}

/// One recording row per plant period: the true state at t_k and the input held over
/// [t_k, t_k + T), as `simulate` records it.
pub fn recording_from_plant<const N: usize, const M: usize>(
    log: &PlantLog<N, M>,
    reference: &Reference<M>,
    funnel: &ExponentialFunnel,
) -> Recording<N, M> {
    let mut rec = Recording::with_capacity(log.rows().len());
    for r in log.rows() {
        let t = r.t.as_secs_f64();
        let y_ref = reference.evaluate(t)[0];
        rec.push(&Sample {
            t,
            q: &r.q,
            v: &r.v,
            command: &r.command,
            y: &r.y,
            y_ref: &y_ref,
            funnel: funnel.radius(t),
            g_norm: r.g_norm,
            gv_norm: r.gv_norm,
        });
    }
    rec
}

fn recording_from_controller<const N: usize, const M: usize>(
    out: &Path,
    reference: &Reference<M>,
    funnel: &ExponentialFunnel,
) -> anyhow::Result<Recording<N, M>> {
    use std::io::BufRead;
    let path = out.join("controller.csv");
    let file = std::io::BufReader::new(std::fs::File::open(&path)?);
    let mut lines = file.lines();
    let header = lines.next().transpose()?.unwrap_or_default();
    let names: Vec<String> = header.split(',').map(str::to_owned).collect();
    let col = |n: &str| names.iter().position(|h| h == n);
    let idx =
        |n: String| col(&n).ok_or_else(|| anyhow::anyhow!("{}: no column {n}", path.display()));
    let seq_col = idx("state_seq".into())?;
    let t_col = idx("state_t_ns".into())?;
    let pick = |prefix: &str, count: usize| -> anyhow::Result<Vec<usize>> {
        (1..=count).map(|i| idx(format!("{prefix}{i}"))).collect()
    };
    let (qc, vc, yc) = (pick("mq", N)?, pick("mv", N)?, pick("my", M)?);
    let (uc, ffc, fbc) = (pick("u", M)?, pick("uff", M)?, pick("ufb", M)?);
    let mut rows = Vec::new();
    let mut last_seq = None;
    for line in lines {
        let line = line?;
        let f: Vec<&str> = line.split(',').collect();
        let Some(seq) = f.get(seq_col).and_then(|s| s.parse::<u64>().ok()) else {
            continue;
        };
        if last_seq == Some(seq) {
            continue;
        }
        last_seq = Some(seq);
        let num = |c: &[usize]| -> Vec<f64> {
            c.iter()
                .map(|&i| f[i].parse().unwrap_or(f64::NAN))
                .collect()
        };
        let t = Nanos(f[t_col].parse().unwrap_or(0)).as_secs_f64();
        rows.push((
            t,
            Vector::<N>::from_column_slice(&num(&qc)),
            Vector::<N>::from_column_slice(&num(&vc)),
            Vector::<M>::from_column_slice(&num(&yc)),
            funnelrt_shared::signals::Command {
                u: Vector::<M>::from_column_slice(&num(&uc)),
                u_ff: Vector::<M>::from_column_slice(&num(&ffc)),
                u_fb: Vector::<M>::from_column_slice(&num(&fbc)),
                ..Default::default()
            },
        ));
    }
    let mut rec = Recording::with_capacity(rows.len());
    for (t, q, v, y, command) in &rows {
        let y_ref = reference.evaluate(*t)[0];
        rec.push(&Sample {
            t: *t,
            q,
            v,
            command,
            y,
            y_ref: &y_ref,
            funnel: funnel.radius(*t),
            g_norm: f64::NAN,
            gv_norm: f64::NAN,
        });
    }
    Ok(rec)
}

/// Prints the end-of-run summary lines (figures, timing, faults) to stdout.
pub fn print_outcome(outcome: &RunOutcome) -> anyhow::Result<()> {
    println!("{}", serde_json::to_string_pretty(&outcome.summary)?);
    let t = &outcome.timing;
    println!(
        "timing: {} cycles at {} us, deadline misses {}, wake-up lateness p50 {:.1} us, p99 {:.1} us, \
         p99.9 {:.1} us, max {:.1} us; state-to-input p50 {:.1} us, p99 {:.1} us, max {:.1} us; \
         late inputs {}, safe-input steps {}",
        t.cycles,
        t.period_us,
        t.deadline_misses,
        t.lateness.p50_us,
        t.lateness.p99_us,
        t.lateness.p99_9_us,
        t.lateness.max_us,
        t.state_to_input.p50_us,
        t.state_to_input.p99_us,
        t.state_to_input.max_us,
        t.late_inputs.map_or("n/a".into(), |v| v.to_string()),
        t.safe_steps.map_or("n/a".into(), |v| v.to_string()),
    );
    if let Some(warnings) = outcome.controller["rt_warnings"].as_array() {
        for w in warnings.iter().filter_map(|w| w.as_str()) {
            println!("warning (controller): {w}");
        }
    }
    // Only the files that are there: a killed process leaves no log of its own.
    let written: Vec<&str> = [
        "run.csv",
        "summary.json",
        "plot.svg",
        "timing.json",
        "controller.csv",
        "controller.json",
        "plant.csv",
        "plant.json",
    ]
    .into_iter()
    .filter(|f| outcome.out.join(f).exists())
    .collect();
    println!("wrote {}/{{{}}}", outcome.out.display(), written.join(","));
    Ok(())
}
