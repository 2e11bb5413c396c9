//! `funnelrt`: the command line. Parses, loads and validates at setup, runs, reports; exit code
//! 0 on success (for `simulate` and `run`: the run completed and held the funnel, every level
//! of a funnel law included), 1 on any error (bad scenario, unavailable controller, failed or
//! incomplete run), 2 on bad usage, 3 when a `simulate` or `run` completed but left the funnel
//! (one line on stderr says when and by how much).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Args, Parser, Subcommand};
use funnelrt::feedforward::{default_table_path, generate_with_progress, write_plot};
use funnelrt::record::{EXIT_LEFT_FUNNEL, LeftFunnel};
use funnelrt::run::external_plant::PlantSelection;
use funnelrt::run::two_hosts::{FaultWindow, TwoHosts};
use funnelrt::run::{RunSettings, print_outcome};
use funnelrt::simulate::{SimError, default_out_dir, simulate_scenario_with};
use funnelrt_bridge::Role;
use funnelrt_bridge::cli::{BridgeArgs, ZenohArgs};
use funnelrt_controller::choice::ControllerChoice;
use funnelrt_controller::feedforward::bvp::BvpOptions;
use funnelrt_controller::feedforward::phase::rest_phase;
use funnelrt_controller::feedforward::{BoundaryKind, GeneratorOptions};
use funnelrt_controller::feedforward_law::LookupPoint;
use funnelrt_controller::run_table::FeedforwardOptions;
use funnelrt_controller::{cli as controller_cli, cli::ControllerArgs};
use funnelrt_plant_process::cli::{self as plant_cli, PlantArgs, PlantChoice};
use funnelrt_shared::console::say_line;
use funnelrt_shared::realtime::WaitMode;
use funnelrt_shared::scenario::Scenario;
use funnelrt_shared::sweep::RangeSet;
use funnelrt_shared::table::{FeedforwardTable, Interpolation};

/// Funnel tracking control of underactuated, non-minimum-phase multibody systems
/// (servo-constraint feedforward + funnel feedback).
#[derive(Parser)]
#[command(
    name = "funnelrt",
    version,
    propagate_version = true,
    after_help = "Example:\n  funnelrt simulate scenarios/b-mismatch.toml --controller ff+fb\n\n\
                  Exit codes: 0 success; 1 bad scenario, unavailable controller or failed run; \
                  2 bad usage.\nTheory and methods: docs/ in the repository."
)]
struct Cli {
    /// Without a subcommand: `run scenarios/b-mismatch.toml --controller ff+fb` and print the
    /// summary.
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Subcommand)]
enum Command {
    /// Simulate a scenario in one process, faster than real time, and record it.
    ///
    /// The plant (the scenario's TRUE model with its disturbances and sensor noise) is
    /// integrated at the control rate with the input held over each period; the controller
    /// sees only the measurements. Writes into the output directory:
    ///   run.csv       one row per control sample: t, q1..qn, v1..vn, u1..um, uff1..uffm,
    ///                 ufb1..ufbm, y1..ym, yref1..yrefm, e_norm, funnel (true state and
    ///                 output; funnel = allowed |e| = 1/phi(t))
    ///   summary.json  max_e, rms_e, min_margin, max_u, max_abs_u (max |u_i|), max_ufb,
    ///                 max_ufb_late, rms_ufb, max_g, max_gv, gain_saturations, funnel_breaches,
    ///                 input_saturations (control steps with the status bit),
    ///                 first_input_saturation, samples, deadline_misses, scenario, controller,
    ///                 rate_hz
    ///   plot.svg      |e| inside the funnel (log scale) and the inputs over time
    /// and prints the summary in words (--json: summary.json alone on stdout). The controller
    /// defaults to ff+fb, as for `run`. A run that fails midway still writes what it recorded
    /// and exits with code 1; a run that completed but left the funnel (the true error, or a
    /// level of the funnel law) exits with code 3 and says when and by how much.
    #[command(verbatim_doc_comment)]
    Simulate(SimulateArgs),
    /// Run a scenario in real time: controller and plant as two processes on two cores.
    ///
    /// Starts this executable's `controller` subcommand pinned to core 0 and its `plant`
    /// subcommand pinned to core 1, connected by iceoryx2 shared memory (docs/protocol.md), at the
    /// scenario's control rate with absolute deadlines. Waits for the horizon and writes into
    /// the output directory the same run.csv, summary.json and plot.svg as `simulate` (from the
    /// plant's true state), plus
    ///   timing.json      loop-period histogram, wake-up lateness p50/p99/p99.9/max, deadline
    ///                    misses, state-to-input latency, late and safe plant inputs
    ///   controller.csv   one row per controller cycle (deadline, wake, publish, state answered,
    ///                    command, measured state); controller.json: counters, stale episodes,
    ///                    rejected states by reason, real-time warnings
    ///   plant.csv        one row per plant period (true state, input held, timing);
    ///                    plant.json: counters
    /// SIGINT/SIGTERM stop both processes; what was recorded is still written. Exit code 0
    /// when the run completed and held the funnel, 3 when it completed but left it (one line
    /// says when and by how much), 1 when it failed or did not complete.
    #[command(verbatim_doc_comment)]
    Run(RunArgs),
    /// Compute a scenario's feedforward table (servo-constraint inverse model).
    ///
    /// From the scenario's NOMINAL model and reference: minimum-phase models (A1) by forward
    /// integration of the internal dynamics; non-minimum-phase ones (A2, B) by a collocation
    /// BVP (Lobatto IIIA, Newton on a banded system, mesh refinement to --tol) with rest at
    /// both ends, so that u_ff starts before the reference moves (pre-actuation). Writes
    ///   FILE          the table (binary, versioned header, checksum); per row t, y_ref,
    ///                 y_ref', y_ref'', u_ff, q_ref, v_ref, eta_ref
    ///   FILE.svg      u_ff(t) and y_ref(t), with a line where y_ref starts moving
    ///   --csv FILE    the same rows as CSV (t,yref1..,dyref1..,ddyref1..,uff1..,q1..,v1..,eta1..)
    /// and prints one line: method, residual, nodes, solve time. See docs/feedforward.md.
    #[command(verbatim_doc_comment)]
    Feedforward(FeedforwardArgs),
    /// Run the three-way comparison and write docs/results.md with the plots beside it.
    ///
    /// Simulates scenarios/{a1,a2,a2-mismatch,b-nominal,b-mismatch}.toml with ff, fb, ff+fb
    /// and the ff+lqr baseline at their scenario rates, then the B-mismatch control-rate
    /// sweep, and writes
    ///   OUT/results.md         the docs/benchmark-systems.md table (max |e|, RMS |e|, min margin,
    ///                          max |u|, max |u_fb|, max |u_fb| after 0.2 s, RMS |u_fb|,
    ///                          max |g|, max |Gv|, rate, deadline misses) and the sweep
    ///   OUT/results/*.svg      the plot of every run
    /// The runs themselves (run.csv, summary.json) go to --work.
    #[command(verbatim_doc_comment)]
    Results(ResultsArgs),
    /// Find the lowest control rate at which fb and ff+fb hold the funnel on a scenario.
    ///
    /// Runs fb and ff+fb at each rate (the scenario's gains unchanged) and prints the
    /// docs/benchmark-systems.md figures per run and the lowest rate that held the funnel.
    #[command(verbatim_doc_comment)]
    RateSweep(RateSweepArgs),
    /// Which plants the non-minimum-phase law's guarantee covers (docs/funnel-feedback.md §5b).
    ///
    /// Linearizes the scenario's TRUE plant along the nominal feedforward reference and checks
    /// the theorem's plant hypotheses: (H1) the zeros of the law's new output on the true plant
    /// are stable (inside the loop's band), (H2) the true high-frequency gain keeps the nominal
    /// sign with margin, (H3) the feedforward's error drives the top level within its authority,
    /// (H4) the residual floor of the y error stays within its share of the funnel.
    /// Then, for each model parameter alone, finds by bisection how far it may move from the
    /// nominal value (up to ±--limit) with the plant still covered. Prints both; --json FILE
    /// writes them. `simulate` and `run` report the first part in summary.json
    /// (certificate.plant). An estimate (frozen-time zeros of a linearization), conservative
    /// by its margins: it may call a plant that holds "not covered", not the other way round
    /// on the cases tested (tests/funnel_coverage.rs).
    #[command(verbatim_doc_comment)]
    Coverage(CoverageArgs),
    /// Single-case robustness on B-mismatch: noise, delay, actuator limits, mismatch diagnosis.
    ///
    /// Simulates fb, ff+fb and ff+lqr on SCENARIO with velocity noise sigma_v = 1e-4 rad/s, a
    /// one-sample measurement delay and both; finds by bisection the lowest actuator limit
    /// |u_i| <= u_max at which each still holds the funnel, with the law told the limit
    /// ([control] knows_input_limit = true) and not; and diagnoses the plant variants d = 0,
    /// k -30 %, m_t +30 % (true vs nominal zero dynamics, the law's residual, the dynamics left
    /// when the law holds its outputs, the growth of |e| at rest). Rewrites only the blocks
    /// `<!-- BEGIN GENERATED: robustness-* -->` .. `<!-- END GENERATED: robustness-* -->` of
    /// --doc (missing ones are appended; text outside them is kept). Runs go to --work.
    #[command(verbatim_doc_comment)]
    Robustness(RobustnessArgs),
    /// Monte Carlo robustness sweep: draw plant variants from the scenario's [sweep] ranges.
    ///
    /// Each draw sets the swept plant parameters to nominal*(1 + r*(2U - 1)), a constant
    /// disturbance force (coordinate, value, start time), an initial offset (five-bar: tip up to
    /// initial_offset in any direction, assembled in the drawn plant; car: car position) and a
    /// fresh noise seed, from its own stream seeded by (--seed, draw index). Every draw runs
    /// with every controller in process (the loop of `simulate`); the feedforward table and the
    /// laws are set up once for the nominal model. Parallel on --threads; the files are the
    /// same for a given seed whatever the thread count. Writes into the output directory:
    ///   sweep.csv   one row per draw x controller: draw, controller, the drawn values
    ///               (parameters, dist_coordinate, dist_value, dist_t_start, offset_x,
    ///               offset_y, noise_seed, mismatch), max_e, min_margin, rms_ufb, max_u,
    ///               held (true |e| inside the funnel for the whole run), lost (|e| beyond
    ///               10x the funnel or the plant failed), warned (the law set GAIN_SATURATED,
    ///               FUNNEL_BREACH or a safe-input bit before that), completed, t_lost
    ///   sweep.json  per controller: held, held_fraction, min_margin_p05, min_margin_p50,
    ///               max_e_p95, rms_ufb_p50, runs, completed, lost, lost_without_warning
    ///   sweep.svg   held fraction against the size of the mismatch; min-margin distribution
    /// and prints sweep.json. See docs/robustness.md.
    #[command(verbatim_doc_comment)]
    Sweep(SweepArgs),
    /// Watch a running run live: |e| against the funnel, margins, gains, timing, faults.
    ///
    /// Reads the controller's telemetry and the plant's state channel of a run started with
    /// `funnelrt run` (a reader only: the loop does not wait for it; attach and detach at any
    /// time). Shows |e| against the funnel over the last 5 s (log scale), the minimum margin
    /// so far, the law's gains, deadline misses, stale cycles, rejected states, the status
    /// bits of the controller and the plant, and a wake-up lateness histogram. Started before
    /// the run, it says "waiting for a funnelrt run…" once and attaches when the run appears.
    /// Figures over the samples seen say "since attach" when it attached late. When the run
    /// ends (no telemetry for --idle seconds) it shows the run's own figures from its
    /// summary.json and waits for the next run; q, Esc or Ctrl-C end it.
    ///   --plain       one `key=value` line per 100 ms on stdout instead of the screen
    ///   --csv FILE    every telemetry sample seen, one row each (columns: docs/monitoring.md)
    ///   --once        one run only: --plain exits when it ends
    ///   --wait-for S  give up when no run appeared within S seconds
    /// Without --services it attaches to the only running run, or lists the running ones.
    #[command(verbatim_doc_comment)]
    Monitor(MonitorArgs),
    // The two processes of `run`, each alone (their help is the argument structs' doc): what
    // `run` starts, and what a user starts to pair one with a plant or controller of their own.
    Controller(ControllerNode),
    Plant(PlantNode),
    /// Carry a run's services between two hosts over zenoh (one bridge per host).
    ///
    /// Runs beside the controller (--role controller: sends control_input and telemetry,
    /// receives plant_state) or the plant (--role plant) in that host's iceoryx2 instance, and
    /// meets the other host's bridge at explicit zenoh endpoints (one side --listen, the other
    /// --connect; scouting is off). Received samples are checked (frame, payload type,
    /// sequence), their times translated into this host's clock (estimated by ping-pong with
    /// the peer) and published locally at once. `funnelrt controller/plant --zenoh-listen or
    /// --zenoh-connect` start it for you; `funnelrt run --two-hosts` starts both. Writes
    /// bridge-<role>.json into --out at the end (SIGINT/SIGTERM). docs/protocol.md, "Two hosts".
    #[command(verbatim_doc_comment)]
    Bridge(BridgeArgs),
}

/// The real-time controller process (see `funnelrt-controller --help` for the whole text),
/// alone or, with --zenoh-listen/--zenoh-connect, on one host of two beside its bridge.
#[derive(Args)]
struct ControllerNode {
    #[command(flatten)]
    args: ControllerArgs,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

/// The real-time plant process (see `funnelrt-plant --help` for the whole text), alone or,
/// with --zenoh-listen/--zenoh-connect, on one host of two beside its bridge.
#[derive(Args)]
struct PlantNode {
    #[command(flatten)]
    args: PlantArgs,
    #[command(flatten)]
    zenoh: ZenohArgs,
}

#[derive(Args)]
struct ResultsArgs {
    /// Directory to write results.md and results/*.svg into.
    #[arg(long, default_value = "docs")]
    out: PathBuf,
    /// Directory of the scenario files.
    #[arg(long, default_value = "scenarios")]
    scenarios: PathBuf,
    /// Directory for the individual runs.
    #[arg(long, default_value = "out/results")]
    work: PathBuf,
}

#[derive(Args)]
struct RobustnessArgs {
    /// Scenario file (TOML) of benchmark B.
    #[arg(default_value = "scenarios/b-mismatch.toml")]
    scenario: PathBuf,
    /// The Markdown document whose generated blocks are rewritten.
    #[arg(long, default_value = "docs/robustness.md")]
    doc: PathBuf,
    /// Directory for the individual runs.
    #[arg(long, default_value = "out/robustness")]
    work: PathBuf,
}

fn robustness(args: &RobustnessArgs) -> anyhow::Result<()> {
    funnelrt::robustness::write_robustness(&funnelrt::robustness::RobustnessOptions {
        scenario: args.scenario.clone(),
        doc: args.doc.clone(),
        work: args.work.clone(),
    })?;
    println!("wrote the robustness-* blocks of {}", args.doc.display());
    Ok(())
}

#[derive(Args)]
struct SweepArgs {
    /// Scenario file (TOML) with a [sweep] section, e.g. scenarios/b-mismatch.toml.
    scenario: PathBuf,
    /// Number of draws (1 to 1000000).
    #[arg(long, default_value_t = 100)]
    draws: usize,
    /// Seed of the draws (equal seeds give byte-identical files).
    #[arg(long, default_value_t = 1)]
    seed: u64,
    /// Controllers to run on every draw, comma-separated: none, ff, fb, ff+fb, ff+lqr.
    #[arg(
        long,
        value_enum,
        value_delimiter = ',',
        default_value = "fb,ff+fb,ff+lqr"
    )]
    controllers: Vec<ControllerChoice>,
    /// Which range set of [sweep]: moderate or wide.
    #[arg(long, value_enum, default_value_t = RangeSet::Moderate)]
    ranges: RangeSet,
    /// Output directory [default: out/<scenario name>-sweep].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Worker threads (0: one per core).
    #[arg(long, default_value_t = 0)]
    threads: usize,
    /// Also write the results into this Markdown file (e.g. docs/robustness.md) as the block
    /// `<!-- BEGIN GENERATED: sweep-<scenario>-<ranges> -->`..`<!-- END GENERATED: .. -->`
    /// (replaced if present, appended otherwise; the rest of the file is kept; the file is
    /// created if missing), with sweep.svg copied to robustness/ beside it.
    #[arg(long)]
    doc: Option<PathBuf>,
    /// Falsification sweep: every draw also draws its initial offset anywhere inside 0.9 ε0, a
    /// velocity noise level up to 1e-3, a control rate from the R10 grid 50..1000 Hz and, with
    /// the range set's falsify_disturbance, a step or pulse on any coordinate; fb and ff+fb rows
    /// carry the run certificate's verdict (columns rate_hz, v_std, added_*, level_breaches,
    /// held_levels, covered, refused_by: the first claim that fails), and sweep.json counts the
    /// covered-but-failed runs (must be 0), the covered share of the runs that held the funnel
    /// and every level, and which claim refused how many runs (refused_by).
    #[arg(long)]
    falsify: bool,
}

fn sweep(args: &SweepArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| funnelrt::sweep::default_out_dir(&scenario));
    let settings = funnelrt::sweep::SweepSettings {
        draws: args.draws,
        seed: args.seed,
        controllers: args.controllers.clone(),
        ranges: args.ranges,
        threads: args.threads,
        progress: true,
        falsify: args.falsify,
    };
    let start = std::time::Instant::now();
    let result = funnelrt::sweep::sweep_to_files(&scenario, &settings, &out, args.doc.as_deref())
        .with_context(|| format!("sweeping {}", args.scenario.display()))?;
    print!("{}", funnelrt::sweep::report::json(&result));
    println!(
        "{} runs in {:.1} s; wrote {}/{{sweep.csv,sweep.json,sweep.svg}}{}",
        result.rows.len(),
        start.elapsed().as_secs_f64(),
        out.display(),
        args.doc
            .as_ref()
            .map(|d| format!(" and the block of {}", d.display()))
            .unwrap_or_default()
    );
    Ok(())
}

#[derive(Args)]
struct MonitorArgs {
    /// Service prefix of the run (printed by `funnelrt run` at start) [default: the only
    /// running run].
    #[arg(long)]
    services: Option<String>,
    /// One line per 100 ms on stdout (for logs and pipes) instead of the terminal screen.
    #[arg(long)]
    plain: bool,
    /// Record every telemetry sample seen into this CSV file.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// End after this many seconds without telemetry (the run is over).
    #[arg(long, default_value_t = 2.0)]
    idle: f64,
    /// Watch one run: with --plain exit when it ends; the screen keeps its last picture until
    /// a key instead of following the next run.
    #[arg(long)]
    once: bool,
    /// Give up after this many seconds when no run appears [default: wait as long as it takes;
    /// 0: refuse at once when none runs].
    #[arg(long, value_name = "SECONDS")]
    wait_for: Option<f64>,
}

fn monitor(args: &MonitorArgs) -> anyhow::Result<()> {
    if !(args.idle.is_finite() && args.idle > 0.0 && args.idle <= 3600.0) {
        anyhow::bail!("--idle {}: allowed 0 to 3600 (s)", args.idle);
    }
    if let Some(w) = args.wait_for
        && !(w.is_finite() && (0.0..=86_400.0).contains(&w))
    {
        anyhow::bail!("--wait-for {w}: allowed 0 to 86400 (s)");
    }
    let view = funnelrt::monitor::run(&funnelrt::monitor::MonitorOptions {
        prefix: args.services.clone(),
        plain: args.plain,
        csv: args.csv.clone(),
        idle: std::time::Duration::from_secs_f64(args.idle),
        wait_for: args.wait_for.map(std::time::Duration::from_secs_f64),
        once: args.once,
    })?;
    eprintln!(
        "funnelrt monitor: {} telemetry samples seen, {} missed ({:.1} % seen)",
        view.received,
        view.missed,
        100.0 * view.coverage()
    );
    Ok(())
}

#[derive(Args)]
struct CoverageArgs {
    /// Scenario file (TOML) with law = "non-minimum-phase", e.g. scenarios/b-mismatch.toml.
    scenario: PathBuf,
    /// Largest relative parameter change the scan tries (0.5 = ±50 %), in (0, 0.95].
    #[arg(long, default_value_t = 0.5)]
    limit: f64,
    /// Also write the verdict and the ranges as JSON to this file.
    #[arg(long)]
    json: Option<PathBuf>,
}

fn coverage(args: &CoverageArgs) -> anyhow::Result<()> {
    if !(args.limit > 0.0 && args.limit <= 0.95) {
        anyhow::bail!("--limit = {}: allowed 0 < limit <= 0.95", args.limit);
    }
    let scenario = Scenario::load(&args.scenario)?;
    let table =
        funnelrt_controller::run_table::table_for_run(&scenario, &FeedforwardOptions::default())?;
    let Some(plant) = funnelrt::coverage::scenario_coverage(&scenario, &table)? else {
        anyhow::bail!(
            "{}: law = \"minimum-phase\": its guarantee needs no new output, nothing to check",
            args.scenario.display()
        );
    };
    println!(
        "{}: {}",
        scenario.name,
        funnelrt::coverage::describe(&plant)
    );
    let ranges =
        funnelrt::coverage::parameter_ranges(&scenario, &table, args.limit)?.unwrap_or_default();
    println!(
        "each parameter alone, from the nominal model (covered range, up to ±{:.0} %):",
        100.0 * args.limit
    );
    // Names in one column: the built-in models' fit in 4, a file's keys are longer.
    let width = ranges.iter().map(|r| r.name.len()).fold(4, usize::max);
    for r in &ranges {
        println!(
            "  {:width$} -{:5.1} % .. +{:5.1} %",
            r.name,
            100.0 * r.decrease,
            100.0 * r.increase
        );
    }
    if let Some(path) = &args.json {
        let text = serde_json::to_string_pretty(&serde_json::json!({
            "scenario": scenario.name,
            "plant": plant,
            "limit": args.limit,
            "parameters": ranges,
        }))?;
        std::fs::write(path, text + "\n").with_context(|| format!("writing {}", path.display()))?;
    }
    Ok(())
}

#[derive(Args)]
struct RateSweepArgs {
    /// Scenario file (TOML), e.g. scenarios/b-mismatch.toml.
    scenario: PathBuf,
    /// Control rates to try (Hz), comma-separated [default: 1000,500,200,100,80,70,60,50,45,40,35,30,25].
    #[arg(long, value_delimiter = ',')]
    rates: Option<Vec<f64>>,
    /// Directory for the individual runs.
    #[arg(long, default_value = "out/rate-sweep")]
    work: PathBuf,
}

fn results(args: &ResultsArgs) -> anyhow::Result<()> {
    let rates = funnelrt::results::default_sweep_rates();
    funnelrt::results::write_results(&args.scenarios, &args.out, &args.work, &rates)?;
    println!("wrote {}", args.out.join("results.md").display());
    Ok(())
}

fn rate_sweep(args: &RateSweepArgs) -> anyhow::Result<()> {
    let rates = args
        .rates
        .clone()
        .unwrap_or_else(funnelrt::results::default_sweep_rates);
    if let Some(bad) = rates
        .iter()
        .find(|r| !(r.is_finite() && **r >= 1.0 && **r <= 1e6))
    {
        anyhow::bail!("--rates: {bad} is outside 1 to 1e6 (Hz)");
    }
    let outcomes = funnelrt::results::rate_sweep(&args.scenario, &rates, &args.work)?;
    print!("{}", funnelrt::results::sweep_table(&outcomes));
    print!("{}", funnelrt::results::sweep_summary(&outcomes));
    Ok(())
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum BoundaryArg {
    /// Start on the unstable manifold of the initial rest, end on the stable manifold of the
    /// final rest (linearized), on the scenario horizon.
    Stable,
    /// eta1 prescribed at its rest values at both ends of the horizon extended by --extension.
    Pinned,
}

#[derive(Args)]
struct FeedforwardArgs {
    /// Scenario file (TOML), e.g. scenarios/b-nominal.toml.
    scenario: PathBuf,
    /// Table file to write [default: out/<scenario name>.fft].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Also write the table as CSV to this file.
    #[arg(long)]
    csv: Option<PathBuf>,
    /// Boundary conditions of the BVP (non-minimum-phase models only).
    #[arg(long, value_enum, default_value_t = BoundaryArg::Stable)]
    boundary: BoundaryArg,
    /// Extension of the horizon on each side for --boundary pinned (s).
    #[arg(long, default_value_t = 2.0)]
    extension: f64,
    /// Tolerance of the BVP: bound on each interval's RMS scaled residual.
    #[arg(long, default_value_t = 1e-8)]
    tol: f64,
    /// Table sample period (s) [default: half the control period].
    #[arg(long)]
    sample_period: Option<f64>,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum LookupArg {
    /// At t_k + T/2: compensates the zero-order hold's half-sample delay.
    Middle,
    /// At t_k: the hold delays u_ff by T/2.
    Start,
}

#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum InterpolationArg {
    /// Linear between rows.
    Linear,
    /// Catmull-Rom cubic through four rows.
    Cubic,
}

#[derive(Args)]
struct SimulateArgs {
    /// Scenario file (TOML), e.g. scenarios/b-mismatch.toml.
    scenario: PathBuf,
    /// Controller: none (zero input), ff (feedforward), fb (funnel feedback), ff+fb, ff+lqr
    /// (feedforward plus the LQR baseline, docs/lqr.md); the same default as `run`.
    #[arg(long, value_enum, default_value_t = ControllerChoice::FfFb)]
    controller: ControllerChoice,
    /// Output directory [default: out/<scenario name>-<controller>].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Print summary.json on stdout (and nothing else there) instead of the summary in words.
    #[arg(long)]
    json: bool,
    /// Feedforward table (from `funnelrt feedforward`); refused if built for another model,
    /// reference or horizon [default: computed in memory at setup].
    #[arg(long)]
    table: Option<PathBuf>,
    /// Where in each hold interval the feedforward table is read.
    #[arg(long, value_enum, default_value_t = LookupArg::Middle)]
    ff_lookup: LookupArg,
    /// Interpolation between feedforward table rows.
    #[arg(long, value_enum, default_value_t = InterpolationArg::Linear)]
    ff_interpolation: InterpolationArg,
}

#[derive(Args)]
struct RunArgs {
    /// Scenario file (TOML), e.g. scenarios/b-mismatch.toml.
    scenario: PathBuf,
    /// Controller: none (zero input), ff (feedforward), fb (funnel feedback), ff+fb, ff+lqr
    /// (feedforward plus the LQR baseline, docs/lqr.md).
    #[arg(long, value_enum, default_value_t = ControllerChoice::FfFb)]
    controller: ControllerChoice,
    /// Output directory [default: out/<scenario name>-<controller>-rt].
    #[arg(long)]
    out: Option<PathBuf>,
    /// Feedforward table (from `funnelrt feedforward`) for both processes, checked at the
    /// start; refused if built for another model, reference or horizon [default: solved once
    /// at setup, when the law or the plant's initial state needs one].
    #[arg(long)]
    table: Option<PathBuf>,
    /// After the state went stale, the controller commands the feedforward open loop for this
    /// many periods before its safe input (0 to 1000; 0: the safe input at once; passed to
    /// `funnelrt controller`) [default: 10].
    #[arg(long, value_parser = clap::value_parser!(u32).range(0..=1000))]
    stale_grace_periods: Option<u32>,
    /// The controller calls the state stale after this many periods without a new valid one
    /// (1 to 1000000; passed to `funnelrt controller`). A replay reproduces a recording bit
    /// for bit when both ran with a value that covers the machine's stalls (docs/protocol.md)
    /// [default: 3].
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..=1_000_000))]
    stale_periods: Option<u32>,
    /// Start no plant: wait for an external one speaking docs/protocol.md (e.g.
    /// python/plant_a1.py) on the service prefix printed at start (see --services).
    #[arg(long)]
    external_plant: bool,
    /// Which plant runs behind the controller: scenario, nominal, perturbed, disturbed,
    /// noisy (our plant process with the scenario's [plant] or one deviation of it alone);
    /// mujoco (benchmark B, or the scenario's mechanism file `model = "PATH.xml"`, simulated by
    /// MuJoCo, python/plant_mujoco.py); python (benchmark A
    /// in Python, python/plant_a1.py); replay:<controller.csv|plant.csv> (our plant process
    /// publishing a recorded run's states in order at the rate: the measured states its law ran
    /// on, which make the same controller command bit for bit what it commanded, or the true
    /// states). The Python plants need python3 with
    /// `pip install mujoco iceoryx2==0.9.3` (FUNNELRT_PYTHON names another interpreter).
    #[arg(long, default_value = "scenario")]
    plant: PlantSelection,
    /// Our plant process waits for the answer to each state before it publishes the next
    /// (`funnelrt plant --lock-step`) instead of keeping the real-time grid: every state is
    /// answered by the input computed from it, whatever the load, so the run equals `funnelrt
    /// simulate` bit for bit (pair it with a large --stale-periods, as a replay; timing figures
    /// mean nothing then). Not with --external-plant, --plant python or mujoco.
    #[arg(long)]
    lock_step: bool,
    /// How both processes wait for their deadlines: sleep, spin, hybrid (sleep to
    /// min(80 us, T/10) before each deadline, then spin; docs/benchmarks.md measures why it is
    /// the default).
    #[arg(long, default_value = "hybrid")]
    wait: WaitMode,
    /// With --wait hybrid: the controller spins this many µs before each deadline instead of
    /// min(80 us, T/10), 0 to 40 % of the period (`funnelrt controller --spin-us`; the 10 kHz
    /// mode of docs/benchmarks.md).
    #[arg(long)]
    spin_us: Option<f64>,
    /// With --wait hybrid: the plant spins this many µs before each of its two waits per period
    /// (state out, input in) instead of min(80 us, T/10), 0 to 40 % of the period (`funnelrt
    /// plant --spin-us`).
    #[arg(long)]
    plant_spin_us: Option<f64>,
    /// When the plant reads the newest input, as a fraction of the period after the
    /// controller's deadline, 0.1 to 0.6 (`funnelrt plant --input-phase`) [default: 0.25; 0.5
    /// with --two-hosts].
    #[arg(long)]
    input_phase: Option<f64>,
    /// Keep both processes SCHED_OTHER, without mlockall.
    #[arg(long)]
    no_rt: bool,
    /// Service name prefix [default: funnelrt/run<pid>].
    #[arg(long)]
    services: Option<String>,
    /// When the plant or the controller dies, keep the other one running (to restart the dead
    /// one by hand on the same --services) instead of ending it a few periods later.
    #[arg(long)]
    wait_for_restart: bool,
    /// Run the controller and the plant on two test hosts on this machine: two network
    /// namespaces joined by a veth pair, each with its own /dev/shm and iceoryx2 root (two
    /// iceoryx2 instances that share nothing), the plant host's CLOCK_MONOTONIC 1000 s ahead,
    /// each process beside its zenoh bridge (`funnelrt bridge`). Needs root; removes the
    /// namespaces at the end, on failure and on Ctrl-C. timing.json gets `two_hosts`: the
    /// bridges' round trip, the clock offset estimate against the true one, their counts.
    #[arg(long)]
    two_hosts: bool,
    /// With --two-hosts, a fault test: take the link down once the run reaches plant time t =
    /// AT s (the newest state the plant host's bridge carried), for FOR seconds of wall time
    /// (`ip link set .. down`, then up), written AT,FOR; timing.json's two_hosts.faults says
    /// when it began.
    #[arg(long, value_name = "AT,FOR", value_parser = parse_window, requires = "two_hosts")]
    link_down: Option<FaultWindow>,
    /// With --two-hosts, a fault test: SIGKILL the plant host's bridge once the run reaches
    /// plant time t = AT s and start a new one FOR seconds (wall time) later, written AT,FOR.
    #[arg(long, value_name = "AT,FOR", value_parser = parse_window, requires = "two_hosts")]
    kill_bridge: Option<FaultWindow>,
}

/// Parses `AT,FOR` (seconds, both ≥ 0 and finite).
fn parse_window(text: &str) -> Result<FaultWindow, String> {
    let bad = || format!("`{text}`: expected AT,FOR in seconds, e.g. 1.5,0.2 (both >= 0)");
    let (at, for_s) = text.split_once(',').ok_or_else(bad)?;
    let num = |s: &str| {
        s.trim()
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite() && *v >= 0.0)
            .ok_or_else(bad)
    };
    Ok(FaultWindow {
        at: num(at)?,
        for_s: num(for_s)?,
    })
}

/// Runs a process (`f`) alone, or beside this host's bridge when `zenoh` asks for one: the
/// bridge is started first (this executable's `bridge` subcommand, same services and output
/// directory) and ended (SIGTERM) after the process.
fn with_bridge(
    role: Role,
    process: &funnelrt_shared::process_args::ProcessArgs,
    zenoh: &ZenohArgs,
    f: impl FnOnce() -> ExitCode,
) -> ExitCode {
    if !zenoh.wanted() {
        return f();
    }
    let exe = match std::env::current_exe() {
        Ok(exe) => exe,
        Err(e) => {
            eprintln!("error: cannot find the running executable to start the bridge: {e}");
            return ExitCode::FAILURE;
        }
    };
    let mut cmd = std::process::Command::new(exe);
    cmd.args([
        "bridge",
        "--role",
        role.name(),
        "--services",
        &process.services,
    ]);
    for e in &zenoh.zenoh_listen {
        cmd.args(["--listen", e]);
    }
    for e in &zenoh.zenoh_connect {
        cmd.args(["--connect", e]);
    }
    if let Some(out) = &process.out {
        cmd.arg("--out").arg(out);
    }
    if process.no_rt {
        cmd.arg("--no-rt");
    }
    let mut child = match cmd.stdin(std::process::Stdio::null()).spawn() {
        Ok(c) => c,
        Err(e) => {
            eprintln!("error: cannot start the bridge: {e}");
            return ExitCode::FAILURE;
        }
    };
    let code = f();
    // SAFETY: plain syscall on the pid of our child.
    unsafe { libc::kill(child.id() as libc::pid_t, libc::SIGTERM) };
    let _ = child.wait();
    code
}

fn bridge(args: &BridgeArgs) -> anyhow::Result<()> {
    // SAFETY: `funnelrt bridge` has started no thread yet (zenoh starts its own in `run`).
    unsafe { funnelrt_bridge::session::use_one_io_runtime() };
    // Its error names the bridge too: the two bridges of a run share the launcher's stderr.
    let report = funnelrt_bridge::run(&args.config())
        .with_context(|| format!("funnelrt bridge ({})", args.role.name()))?;
    say_line(&format!(
        "funnelrt bridge ({}): {}; clock round trip p50 {:.1} us, p99 {:.1} us over {} pings \
         ({} held by {} outages of the link, longest {:.0} ms, left out), peer offset {}",
        report.role,
        report.end_reason,
        report.clock.round_trip_p50_us,
        report.clock.round_trip_p99_us,
        report.clock.exchanges - report.clock.held_by_outage,
        report.clock.held_by_outage,
        report.clock.outages,
        report.clock.longest_silence_ms,
        report
            .clock
            .offset_ns
            .map_or("not estimated".into(), |o| format!("{o} ns")),
    ));
    Ok(())
}

fn run(args: &RunArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    zero_dynamics_phase(&scenario, args.controller)?;
    let out = args.out.clone().unwrap_or_else(|| {
        let mut dir = default_out_dir(&scenario, args.controller);
        dir.as_mut_os_string().push("-rt");
        dir
    });
    let settings = RunSettings {
        scenario: args.scenario.clone(),
        controller: args.controller,
        out,
        table: args.table.clone(),
        stale_grace_periods: args.stale_grace_periods,
        stale_periods: args.stale_periods,
        external_plant: args.external_plant,
        plant: args.plant.clone(),
        lock_step: args.lock_step,
        wait: args.wait,
        spin_us: args.spin_us,
        plant_spin_us: args.plant_spin_us,
        input_phase: args.input_phase,
        no_rt: args.no_rt,
        services: args.services.clone(),
        cores: (0, 1),
        wait_for_restart: args.wait_for_restart,
        two_hosts: args.two_hosts.then_some(TwoHosts {
            link_down: args.link_down,
            bridge_kill: args.kill_bridge,
        }),
    };
    let outcome = funnelrt::run::run(&settings)
        .with_context(|| format!("running {} in real time", args.scenario.display()))?;
    print_outcome(&outcome)?;
    if outcome.summary.completed {
        outcome
            .summary
            .left_funnel()
            .map_or(Ok(()), |l| Err(l.into()))
    } else {
        anyhow::bail!(
            "the run did not complete: {}",
            outcome
                .summary
                .error
                .as_deref()
                .unwrap_or("see controller.json and plant.json")
        )
    }
}

/// `funnelrt` without arguments: B-mismatch in real time with ff+fb.
fn default_run() -> anyhow::Result<()> {
    let relative = PathBuf::from("scenarios/b-mismatch.toml");
    let scenario = if relative.exists() {
        relative
    } else {
        PathBuf::from(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scenarios/b-mismatch.toml"
        ))
    };
    run(&RunArgs {
        scenario,
        controller: ControllerChoice::FfFb,
        out: None,
        table: None,
        stale_grace_periods: None,
        stale_periods: None,
        external_plant: false,
        plant: PlantSelection::Ours(PlantChoice::Scenario),
        lock_step: false,
        wait: WaitMode::Hybrid,
        spin_us: None,
        plant_spin_us: None,
        input_phase: None,
        no_rt: false,
        services: None,
        wait_for_restart: false,
        two_hosts: false,
        link_down: None,
        kill_bridge: None,
    })
}

fn simulate(args: &SimulateArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_out_dir(&scenario, args.controller));
    let ff = FeedforwardOptions {
        table: args.table.clone(),
        lookup: match args.ff_lookup {
            LookupArg::Middle => LookupPoint::Middle,
            LookupArg::Start => LookupPoint::Start,
        },
        interpolation: match args.ff_interpolation {
            InterpolationArg::Linear => Interpolation::Linear,
            InterpolationArg::Cubic => Interpolation::Cubic,
        },
    };
    if let Some(table) = &args.table {
        // Checked whatever the controller: a table given is a table meant to be used.
        FeedforwardTable::read_for_scenario(table, &scenario)?;
    }
    zero_dynamics_phase(&scenario, args.controller)?;
    let print = |summary: &funnelrt::record::Summary| -> anyhow::Result<()> {
        let wrote = format!("wrote {}/{{run.csv,summary.json,plot.svg}}", out.display());
        if args.json {
            println!("{}", serde_json::to_string_pretty(summary)?);
            eprintln!("{wrote}");
        } else {
            print!("{}", summary.describe());
            println!("{wrote}");
        }
        Ok(())
    };
    match simulate_scenario_with(&scenario, args.controller, &ff, &out) {
        Ok(summary) => {
            print(&summary)?;
            summary.left_funnel().map_or(Ok(()), |l| Err(l.into()))
        }
        Err(e) => {
            if let SimError::Run { summary, .. } = &e {
                print(summary.as_ref())?;
            }
            Err(e).with_context(|| format!("simulating {}", args.scenario.display()))
        }
    }
}

/// Setup's phase of the zero dynamics (`docs/mechanisms.md`): the eigenvalues at the initial
/// rest, printed on stderr with the other setup notes (stdout keeps the summary alone) with the
/// feedforward and the law they fit, and for the funnel laws (`fb`, `ff+fb`) checked against `[control] law`: a law that
/// does not fit, or a phase no law fits, is refused before the table and the law are built. A
/// linearization that fails is said and left to the feedforward, whose error names it.
fn zero_dynamics_phase(scenario: &Scenario, controller: ControllerChoice) -> anyhow::Result<()> {
    let say = |line: &str| say_line(&format!("funnelrt: {line}"));
    match rest_phase(scenario) {
        Ok(phase) => {
            say(&phase.describe());
            if matches!(controller, ControllerChoice::Fb | ControllerChoice::FfFb) {
                phase.check_law(scenario.control.law, &scenario.path.display().to_string())?;
            }
        }
        Err(e) => say(&format!("zero dynamics at rest: not linearized ({e})")),
    }
    Ok(())
}

fn feedforward(args: &FeedforwardArgs) -> anyhow::Result<()> {
    let scenario = Scenario::load(&args.scenario)?;
    if !(args.tol.is_finite() && args.tol > 0.0 && args.tol < 1.0) {
        anyhow::bail!("--tol = {}: allowed 0 < tol < 1", args.tol);
    }
    let opts = GeneratorOptions {
        boundary: match args.boundary {
            BoundaryArg::Stable => BoundaryKind::StableInversion,
            BoundaryArg::Pinned => BoundaryKind::PinnedPosition {
                extension: args.extension,
            },
        },
        bvp: BvpOptions {
            tol: args.tol,
            ..BvpOptions::default()
        },
        sample_period: args.sample_period,
        ..GeneratorOptions::default()
    };
    let generated = generate_with_progress(&scenario, &opts)
        .with_context(|| format!("feedforward of {}", args.scenario.display()))?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| default_table_path(&scenario));
    if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    }
    generated.table.write(&out)?;
    let plot = out.with_extension("svg");
    write_plot(&generated.table, &plot).with_context(|| format!("writing {}", plot.display()))?;
    if let Some(csv) = &args.csv {
        generated.table.write_csv(csv)?;
    }
    let r = &generated.report;
    let eig = r
        .eigenvalues_start
        .map(|[a, b]| format!(", internal eigenvalues at rest {a:+.3}/{b:+.3} 1/s"))
        .unwrap_or_default();
    println!(
        "{}: {}{}{eig}; residual {:.2e} (tol {:.0e}), {} nodes, {} Newton iterations, solved in {:.3} s; {} rows at {} ms -> {} (+ {}{})",
        scenario.name,
        r.method,
        if r.boundary.is_empty() {
            String::new()
        } else {
            format!(" [{}]", r.boundary)
        },
        r.rms_residual,
        args.tol,
        r.nodes,
        r.newton_iterations,
        r.solve_seconds,
        generated.table.len(),
        generated.table.sample_period() * 1e3,
        out.display(),
        plot.display(),
        args.csv
            .as_ref()
            .map(|c| format!(", {}", c.display()))
            .unwrap_or_default(),
    );
    Ok(())
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let result = match &cli.command {
        Some(Command::Controller(node)) => {
            return with_bridge(Role::Controller, &node.args.process, &node.zenoh, || {
                controller_cli::main_with(&node.args)
            });
        }
        Some(Command::Plant(node)) => {
            return with_bridge(Role::Plant, &node.args.process, &node.zenoh, || {
                plant_cli::main_with(&node.args)
            });
        }
        Some(Command::Bridge(args)) => bridge(args),
        Some(Command::Simulate(args)) => simulate(args),
        Some(Command::Feedforward(args)) => feedforward(args),
        Some(Command::Run(args)) => run(args),
        Some(Command::Results(args)) => results(args),
        Some(Command::RateSweep(args)) => rate_sweep(args),
        Some(Command::Coverage(args)) => coverage(args),
        Some(Command::Robustness(args)) => robustness(args),
        Some(Command::Monitor(args)) => monitor(args),
        Some(Command::Sweep(args)) => sweep(args),
        None => default_run(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) if e.is::<LeftFunnel>() => {
            say_line(&format!("funnelrt: {e}"));
            ExitCode::from(EXIT_LEFT_FUNNEL)
        }
        Err(e) => {
            say_line(&format!("error: {e:#}"));
            ExitCode::FAILURE
        }
    }
}
