//! Latency and jitter of funnelrt on two cores, next to what the machine itself allows
//! (issue 6; `docs/benchmarks.md` explains every row).
//!
//! `cargo bench --bench latency -- --quick` (under 90 s) or `cargo bench --bench latency`
//! (longer, bounded). Every run writes `target/bench/latency.json`, SVG plots of the
//! histograms next to it, and appends a dated row set to `BENCHMARKS.md`.
//!
//! The binary re-executes itself with `--role NAME` for the peer process of each two-process
//! row (and for the CPU hogs of the loaded rows); each peer is pinned to its core, bounded in
//! time, and killed when its row ends.

#[path = "latency/atomic.rs"]
mod atomic;
#[path = "latency/compute.rs"]
mod compute;
#[path = "latency/cyclictest.rs"]
mod cyclictest;
#[path = "latency/funnelrt.rs"]
mod funnelrt;
#[path = "latency/iox.rs"]
mod iox;
#[path = "latency/load.rs"]
mod load;
#[path = "latency/looptime.rs"]
mod looptime;
#[path = "latency/payload.rs"]
mod payload;
#[path = "latency/plot.rs"]
mod plot;
#[path = "latency/report.rs"]
mod report;
#[path = "latency/scenario_b.rs"]
mod scenario_b;
#[path = "latency/stats.rs"]
mod stats;
#[path = "latency/sys.rs"]
mod sys;
#[path = "latency/tunnel.rs"]
mod tunnel;
#[path = "latency/uds.rs"]
mod uds;

use std::time::Duration;

use funnelrt_shared::realtime::WaitMode;
use looptime::LoopSpec;
use stats::{Policy, Row};

/// What the measuring side and its peer need to know about one two-process row.
pub struct RowSpec {
    /// Core of the measuring process (the plant side).
    pub ping_core: usize,
    /// Core of the peer process (the controller side).
    pub peer_core: usize,
    /// Warm-up before recording (ms).
    pub warmup_ms: u64,
    /// Recording time (ms).
    pub measure_ms: u64,
    /// Scheduling policy of both sides.
    pub policy: Policy,
}

impl RowSpec {
    /// Warm-up in ns.
    pub fn warmup_ns(&self) -> i64 {
        self.warmup_ms as i64 * 1_000_000
    }
    /// Recording time in ns.
    pub fn measure_ns(&self) -> i64 {
        self.measure_ms as i64 * 1_000_000
    }
    /// How long the peer may take to come up (ns).
    pub fn connect_ns(&self) -> i64 {
        5_000_000_000
    }
    /// How long one reply may take before the row fails (ns).
    pub fn reply_timeout_ns(&self) -> i64 {
        1_000_000_000
    }
    /// How long the peer may take to exit after the row.
    pub fn exit_limit(&self) -> Duration {
        Duration::from_secs(3)
    }
    /// The peer's arguments: its core, its hard time limit, and `extra`.
    pub fn peer_args(&self, extra: &[(&str, &str)]) -> Vec<String> {
        let limit = self.warmup_ms + self.measure_ms + 10_000;
        let mut v = vec![
            "--core".to_string(),
            self.peer_core.to_string(),
            "--limit-ms".to_string(),
            limit.to_string(),
        ];
        for (k, val) in extra {
            v.push(k.to_string());
            v.push(val.to_string());
        }
        v
    }
}

/// Command-line options of the measuring process.
struct Options {
    quick: bool,
    /// `--smoke`: every row for a few tenths of a second, nothing appended to BENCHMARKS.md
    /// (CI's check that the bench runs to the end; its figures are no measurement).
    smoke: bool,
    only: Option<String>,
}

impl Options {
    /// Reads the measuring process's arguments; `--bench` is what `cargo bench` adds.
    fn parse(args: &[String]) -> Result<Self, String> {
        let mut opts = Options {
            quick: false,
            smoke: false,
            only: None,
        };
        let mut it = args.iter();
        while let Some(a) = it.next() {
            match a.as_str() {
                "--quick" => opts.quick = true,
                "--smoke" => {
                    opts.smoke = true;
                    opts.quick = true;
                }
                "--bench" => {}
                "--only" => {
                    let p = it
                        .next()
                        .ok_or("--only needs a row-name prefix, e.g. rtt_")?;
                    opts.only = Some(p.clone());
                }
                other => return Err(format!("unknown argument `{other}`")),
            }
        }
        Ok(opts)
    }
}

/// The value after `key` in `args`.
fn arg<'a>(args: &'a [String], key: &str) -> Option<&'a str> {
    args.iter()
        .position(|a| a == key)
        .and_then(|i| args.get(i + 1))
        .map(String::as_str)
}

/// Runs one peer role (a child of the measuring process) and exits.
fn run_role(role: &str, args: &[String]) -> Result<(), String> {
    let core: usize = arg(args, "--core")
        .ok_or("--core missing")?
        .parse()
        .map_err(|e| format!("--core: {e}"))?;
    let limit_ms: i64 = arg(args, "--limit-ms")
        .ok_or("--limit-ms missing")?
        .parse()
        .map_err(|e| format!("--limit-ms: {e}"))?;
    let limit_ns = limit_ms * 1_000_000;
    let path = || arg(args, "--path").ok_or("--path missing");
    sys::pin(core)?;
    match role {
        "atomic-pong" => atomic::pong(path()?, limit_ns),
        "uds-pong" => {
            let mode = uds::Mode::parse(arg(args, "--mode").ok_or("--mode missing")?)?;
            uds::pong(path()?, mode, limit_ns, 1_000_000_000)
        }
        "iox-pong" => iox::pong(path()?, limit_ns),
        "hog" => load::hog(limit_ns),
        "udp-pong" => tunnel::udp_pong(path()?, limit_ns),
        "udp-ping" | "tunnel-ping" => {
            let ms = |key: &str| -> Result<u64, String> {
                arg(args, key)
                    .ok_or(format!("{key} missing"))?
                    .parse()
                    .map_err(|e| format!("{key}: {e}"))
            };
            let out = arg(args, "--out").ok_or("--out missing")?;
            let (warm, measure) = (ms("--warmup-ms")?, ms("--measure-ms")?);
            if role == "udp-ping" {
                tunnel::udp_ping(path()?, warm, measure, out)
            } else {
                funnelrt::tunnel_ping(path()?, warm, measure, out)
            }
        }
        "funnelrt-controller" => {
            let mode = funnelrt::Mode::parse(arg(args, "--mode").ok_or("--mode missing")?)?;
            funnelrt::controller(path()?, mode, limit_ns)
        }
        other => Err(format!("unknown role {other}")),
    }
}

const USAGE: &str = "\
latency: funnelrt round-trip and loop-timing benchmarks (docs/benchmarks.md)

usage: cargo bench --bench latency [-- OPTIONS]
  --quick        a short run (under 90 s) with the same rows
  --smoke        every row for a few tenths of a second (about 30 s in all), to check that the
                 bench runs to the end (CI); appends nothing to BENCHMARKS.md
  --only PREFIX  run only the rows whose name starts with PREFIX (e.g. rtt_, wake_; several
                 separated by commas: rtt_funnelrt_tunnel,rtt_udp); the goals table then
                 lists only the goals whose rows ran
  --help         this text
Writes target/bench/latency.json and *.svg, appends to BENCHMARKS.md.";

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(role) = arg(&args, "--role") {
        let role = role.to_string();
        if let Err(e) = run_role(&role, &args) {
            eprintln!("latency peer {role}: {e}");
            std::process::exit(1);
        }
        return;
    }
    if args.iter().any(|a| a == "--help" || a == "-h") {
        println!("{USAGE}");
        return;
    }
    // `cargo bench` passes --bench; `cargo test --all-targets` runs this binary without it, and
    // the bench must never run as part of the tests.
    if !args.iter().any(|a| a == "--bench") {
        println!(
            "latency: not run (no --bench: started by `cargo test`?); use `cargo bench --bench latency`"
        );
        return;
    }
    let opts = match Options::parse(&args) {
        Ok(o) => o,
        Err(e) => {
            eprintln!("latency: {e}\n\n{USAGE}");
            std::process::exit(2);
        }
    };
    if let Err(e) = run(&opts) {
        eprintln!("latency: {e}");
        std::process::exit(1);
    }
}

fn wanted(opts: &Options, name: &str) -> bool {
    opts.only
        .as_deref()
        .is_none_or(|list| list.split(',').any(|p| name.starts_with(p)))
}

/// How long each part of the run takes.
struct Budget {
    /// One segment of a round-trip row.
    rtt: RowSpec,
    /// Segments per round-trip row, interleaved with the other rows' segments.
    rtt_rounds: u32,
    wake_1khz_s: u64,
    wake_10khz_s: u64,
    load_s: u64,
}

impl Budget {
    fn new(quick: bool, smoke: bool) -> Self {
        let rtt = RowSpec {
            ping_core: PLANT_CORE,
            peer_core: CONTROLLER_CORE,
            warmup_ms: if smoke {
                20
            } else if quick {
                200
            } else {
                500
            },
            measure_ms: if smoke {
                50
            } else if quick {
                500
            } else {
                2000
            },
            policy: Policy("SCHED_OTHER (both sides)".into()),
        };
        if smoke {
            Self {
                rtt,
                rtt_rounds: 1,
                wake_1khz_s: 1,
                wake_10khz_s: 1,
                load_s: 1,
            }
        } else if quick {
            Self {
                rtt,
                rtt_rounds: 4,
                wake_1khz_s: 5,
                wake_10khz_s: 2,
                load_s: 3,
            }
        } else {
            Self {
                rtt,
                rtt_rounds: 5,
                wake_1khz_s: 60,
                wake_10khz_s: 10,
                load_s: 20,
            }
        }
    }
}

/// Core of the measuring (plant) side of the round trips.
const PLANT_CORE: usize = 0;
/// Core of the peer (controller) side, of the loop-timing rows and of cyclictest.
const CONTROLLER_CORE: usize = 1;

/// Collects rows, printing each as it completes, and the reasons of rows that could not run.
struct Run {
    rows: Vec<Row>,
    skipped: Vec<String>,
}

impl Run {
    fn add(&mut self, name: &str, r: Result<Row, String>) {
        match r {
            Ok(row) => {
                let [p50, p99, p999, max] = row.summary();
                println!(
                    "{:<28} p50 {p50:>9}  p99 {p99:>9}  p99.9 {p999:>9}  max {max:>9}  n {:>8}  {}",
                    row.name,
                    row.hist.len(),
                    row.policy.0
                );
                self.rows.push(row);
            }
            Err(e) => self.skip(format!("{name}: {e}")),
        }
    }

    fn skip(&mut self, why: String) {
        println!("skipped {why}");
        self.skipped.push(why);
    }
}

/// Keeps `/dev/cpu_dma_latency` at 0 while alive, as cyclictest does during its own runs, so
/// that our loop rows and cyclictest see the same power-management setting.
struct DmaLatency(#[allow(dead_code)] Option<std::fs::File>);

impl DmaLatency {
    fn hold() -> Self {
        use std::io::Write;
        let f = std::fs::OpenOptions::new()
            .write(true)
            .open("/dev/cpu_dma_latency")
            .ok();
        Self(f.and_then(|mut f| f.write_all(&0i32.to_ne_bytes()).ok().map(|_| f)))
    }
}

/// Runs one loop-timing row on [`CONTROLLER_CORE`] and adds the time the hypervisor stole
/// from that core meanwhile (`steal_ms`), when the kernel reports it.
fn with_steal(row: impl FnOnce() -> Result<Row, String>) -> Result<Row, String> {
    let before = sys::steal_ms(CONTROLLER_CORE);
    let row = row()?;
    Ok(match (before, sys::steal_ms(CONTROLLER_CORE)) {
        (Some(a), Some(b)) => row.with("steal_ms", b.saturating_sub(a)),
        _ => row,
    })
}

fn wake_rows(
    run: &mut Run,
    opts: &Options,
    suffix: &str,
    rates: &[(&str, i64, u64)],
    cyclic: &Result<String, String>,
) {
    let _dma = DmaLatency::hold();
    for &(rate, period_ns, secs) in rates {
        for mode in [WaitMode::Sleep, WaitMode::Spin, WaitMode::Hybrid] {
            let name = format!("wake_{}_{rate}{suffix}", looptime::mode_name(mode));
            if wanted(opts, &name) {
                let spec = LoopSpec {
                    mode,
                    period_ns,
                    duration_ns: secs as i64 * 1_000_000_000,
                    core: CONTROLLER_CORE,
                    fifo_prio: cyclictest::PRIO,
                    fifo_spin: false,
                };
                run.add(&name, with_steal(|| looptime::run(&name, spec)));
            }
        }
        // One SCHED_FIFO spinner (core 1 only, at most 10 s): what spin mode would give if it
        // were allowed SCHED_FIFO, RT throttling included. Quiet 1 kHz only.
        let name = format!("wake_spin_fifo_{rate}{suffix}");
        if suffix.is_empty() && rate == "1khz" && wanted(opts, &name) {
            let spec = LoopSpec {
                mode: WaitMode::Spin,
                period_ns,
                duration_ns: secs.min(10) as i64 * 1_000_000_000,
                core: CONTROLLER_CORE,
                fifo_prio: cyclictest::PRIO,
                fifo_spin: true,
            };
            run.add(&name, with_steal(|| looptime::run(&name, spec)));
        }
        let name = format!("wake_cyclictest_{rate}{suffix}");
        if wanted(opts, &name) {
            match cyclic {
                Ok(bin) => {
                    let period_us = (period_ns / 1000) as u64;
                    let r = with_steal(|| {
                        cyclictest::run(bin, &name, CONTROLLER_CORE, period_us, secs)
                    });
                    run.add(&name, r)
                }
                Err(why) => run.skip(format!("{name}: {why}")),
            }
        }
    }
}

fn base_command(quick: bool) -> &'static str {
    if quick {
        "cargo bench --bench latency -- --quick"
    } else {
        "cargo bench --bench latency --"
    }
}

fn utc_now() -> String {
    std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%d %H:%M:%S UTC"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_else(|| "unknown date".into())
}

fn run(opts: &Options) -> Result<(), String> {
    let machine = report::Machine::describe();
    let when = utc_now();
    let started = std::time::Instant::now();
    println!(
        "latency bench, {} run, {when}\n{}\n",
        if opts.smoke {
            "smoke"
        } else if opts.quick {
            "quick"
        } else {
            "full"
        },
        machine.line()
    );
    let budget = Budget::new(opts.quick, opts.smoke);
    let mut run = Run {
        rows: Vec::new(),
        skipped: Vec::new(),
    };

    // Round trips: the measuring (plant) side on core 0, the peer on core 1, SCHED_OTHER both.
    sys::pin(PLANT_CORE)?;
    type RttRow = (&'static str, fn(&RowSpec) -> Result<Row, String>);
    let rtt: [RttRow; 8] = [
        ("rtt_funnelrt_spin", |s| {
            funnelrt::run(s, funnelrt::Mode::Spin)
        }),
        ("rtt_funnelrt_block", |s| {
            funnelrt::run(s, funnelrt::Mode::Block)
        }),
        ("rtt_atomic", atomic::run),
        ("rtt_uds", |s| uds::run(s, uds::Mode::Block)),
        ("rtt_uds_spin", |s| uds::run(s, uds::Mode::Spin)),
        ("rtt_iceoryx2_spin", iox::run),
        ("rtt_funnelrt_tunnel", tunnel::tunnel),
        ("rtt_udp", tunnel::udp),
    ];
    // Interleaved: every row runs one segment per round and its segments are merged, so that a
    // drift of the shared machine over the run moves all rows alike instead of biasing the ratios
    // the goals are judged by.
    let mut rtt_rows: Vec<(&str, Result<Row, String>)> = Vec::new();
    for round in 1..=budget.rtt_rounds {
        println!("round trips: round {round} of {}", budget.rtt_rounds);
        for (name, f) in rtt.iter().filter(|(name, _)| wanted(opts, name)) {
            let segment = f(&budget.rtt);
            match rtt_rows.iter_mut().find(|(n, _)| n == name) {
                Some((_, merged)) => stats::merge(merged, segment),
                None => rtt_rows.push((name, segment)),
            }
        }
    }
    for (name, row) in rtt_rows {
        run.add(name, row);
    }

    // Loop timing on core 1, quiet, then under a hog on each core.
    let cyclic = if wanted(opts, "wake_") {
        cyclictest::ensure()
    } else {
        Err("not wanted".into())
    };
    sys::pin(PLANT_CORE)?;
    let rates = [
        ("1khz", 1_000_000, budget.wake_1khz_s),
        ("10khz", 100_000, budget.wake_10khz_s),
    ];
    wake_rows(&mut run, opts, "", &rates, &cyclic);
    if wanted(opts, "wake_") {
        let load_ms = (4 * budget.load_s + 10) * 1000;
        match load::Load::start(&[PLANT_CORE, CONTROLLER_CORE], load_ms) {
            Ok(_load) => wake_rows(
                &mut run,
                opts,
                "_load",
                &[("1khz", 1_000_000, budget.load_s)],
                &cyclic,
            ),
            Err(e) => run.skip(format!("*_load rows: {e}")),
        }
    }

    // Compute: the per-cycle work of scenario B and the offline BVP, on the controller core.
    if wanted(opts, "compute_") {
        sys::pin(CONTROLLER_CORE)?;
        let secs = if opts.smoke {
            0.05
        } else if opts.quick {
            0.5
        } else {
            3.0
        };
        match scenario_b::B::load() {
            Ok(b) => {
                run.add("compute_plant_step_b", compute::plant_step(&b, secs));
                run.add(
                    "compute_controller_step_b",
                    compute::controller_step(&b, if opts.quick { 1 } else { 5 }),
                );
                match funnelrt::costs(&b, secs) {
                    Ok(rows) => rows.into_iter().for_each(|r| run.add("", Ok(r))),
                    Err(e) => run.skip(format!("compute_* round-trip pieces: {e}")),
                }
                run.add(
                    "compute_bvp_b",
                    compute::bvp(&b, if opts.quick { 1 } else { 5 }),
                );
            }
            Err(e) => run.skip(format!("compute_* rows: {e}")),
        }
    }

    let mut goals = report::goals(&run.rows, opts.quick);
    if opts.only.is_some() {
        // A partial run judges the goals whose rows it ran; the rest are not this run's.
        goals.retain(|g| g.verdict != report::Verdict::NotEvaluable);
    }
    report::print(&run.rows, &goals, &run.skipped);
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let dir = root.join("target/bench");
    std::fs::create_dir_all(&dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    let json = dir.join("latency.json");
    report::write_json(&json, &run.rows)?;
    let group = |p: &str| {
        run.rows
            .iter()
            .filter(|r| r.name.starts_with(p))
            .collect::<Vec<_>>()
    };
    let plots = [
        (
            "rtt.svg",
            "Round trip plant → controller → plant, cores 0 ↔ 1",
            group("rtt_"),
        ),
        (
            "wake.svg",
            "Wake-up lateness, core 1, quiet",
            group("wake_")
                .into_iter()
                .filter(|r| !r.name.ends_with("_load"))
                .collect(),
        ),
        (
            "wake_load.svg",
            "Wake-up lateness, core 1, CPU hog on both cores",
            run.rows
                .iter()
                .filter(|r| r.name.ends_with("_load"))
                .collect(),
        ),
    ];
    for (file, title, rows) in plots {
        if let Err(e) = plot::percentiles(&dir.join(file), title, &rows) {
            println!("plot {file} failed: {e}");
        }
    }
    let command = match &opts.only {
        Some(p) => format!("{} --only {p}", base_command(opts.quick)),
        None => base_command(opts.quick).trim_end_matches(" --").to_string(),
    };
    if opts.smoke {
        println!(
            "\nsmoke run: wrote {}, {}/*.svg; nothing appended to BENCHMARKS.md",
            json.display(),
            dir.display()
        );
        return Ok(());
    }
    let md = root.join("BENCHMARKS.md");
    let when = format!("{when} (run took {:.0} s)", started.elapsed().as_secs_f64());
    report::append_markdown(
        &md,
        &when,
        &command,
        &machine,
        &run.rows,
        &goals,
        &run.skipped,
    )?;
    println!(
        "\nwrote {}, {}/*.svg, appended to {}",
        json.display(),
        dir.display(),
        md.display()
    );
    Ok(())
}
