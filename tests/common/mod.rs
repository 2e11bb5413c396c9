//! Helpers shared by the integration tests: unique service names and directories, scenario
//! variants, the process binaries and the launcher.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

/// A service prefix no other test (or run) uses: the test's name, the pid and the time.
pub fn unique_prefix(test: &str) -> String {
    let nanos = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.subsec_nanos())
        .unwrap_or(0);
    format!("funnelrt-test/{test}-{}-{nanos}", std::process::id())
}

/// A fresh, empty directory for the test's outputs.
pub fn out_dir(test: &str) -> PathBuf {
    let dir = std::env::temp_dir()
        .join("funnelrt-tests")
        .join(format!("{test}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("create the test's output directory");
    dir
}

/// A scenario file of the repository.
pub fn scenario(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("scenarios")
        .join(name)
}

/// A copy of scenario `name` with `horizon = [0.0, t1]`, written into `dir`.
pub fn with_horizon(name: &str, t1: f64, dir: &Path) -> PathBuf {
    let text = std::fs::read_to_string(scenario(name)).expect("read scenario");
    let mut out = String::new();
    for line in text.lines() {
        if line.starts_with("horizon") {
            out.push_str(&format!("horizon = [0.0, {t1:?}]\n"));
        } else {
            out.push_str(line);
            out.push('\n');
        }
    }
    let path = dir.join(name);
    std::fs::write(&path, out).expect("write scenario variant");
    path
}

/// The `funnelrt-controller` binary.
pub fn controller_bin() -> &'static str {
    env!("CARGO_BIN_EXE_funnelrt-controller")
}

/// The `funnelrt-plant` binary.
pub fn plant_bin() -> &'static str {
    env!("CARGO_BIN_EXE_funnelrt-plant")
}

/// The `funnelrt` binary.
pub fn funnelrt_bin() -> &'static str {
    env!("CARGO_BIN_EXE_funnelrt")
}

/// Runs the launcher `funnelrt` with `args` in the workspace root and waits for it.
pub fn funnelrt(args: &[&str]) -> std::process::Output {
    Command::new(funnelrt_bin())
        .args(args)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .output()
        .expect("the binary runs")
}

/// Captured output as text.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Starts `bin` with `args` (stdout and stderr inherited, so failures show in the test log).
pub fn start(bin: &str, args: &[&str]) -> Child {
    Command::new(bin)
        .args(args)
        .stdin(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("start {bin}: {e}"))
}

/// Waits for `child` to exit, killing it after `limit` (a hung child fails the test instead of
/// hanging it). Returns whether it exited successfully on its own.
pub fn wait_bounded(child: &mut Child, limit: Duration) -> bool {
    wait_bounded_code(child, limit) == Some(0)
}

/// Sends `signal` to `child`.
pub fn signal(child: &Child, signal: i32) {
    // SAFETY: plain syscall on a child of this test.
    unsafe { libc::kill(child.id() as i32, signal) };
}

/// Reads a JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("parse {}: {e}", path.display()))
}

/// The columns of a CSV file with a header, as strings.
pub fn csv(path: &Path) -> (Vec<String>, Vec<Vec<String>>) {
    let text =
        std::fs::read_to_string(path).unwrap_or_else(|e| panic!("read {}: {e}", path.display()));
    let mut lines = text.lines();
    let header: Vec<String> = lines
        .next()
        .unwrap_or_default()
        .split(',')
        .map(str::to_owned)
        .collect();
    let rows = lines
        .map(|l| l.split(',').map(str::to_owned).collect())
        .collect();
    (header, rows)
}

/// Column `name` of a CSV read by [`csv`].
pub fn column<'a>(header: &[String], rows: &'a [Vec<String>], name: &str) -> Vec<&'a str> {
    let i = header
        .iter()
        .position(|h| h == name)
        .unwrap_or_else(|| panic!("no column {name}"));
    rows.iter().map(|r| r[i].as_str()).collect()
}

/// The ff+fb law for a five-bar scenario, set up as `funnelrt run` sets it up: the
/// feedforward table generated once, the reference from the rest configuration.
pub struct BestFiveBarLaw {
    /// The law chosen (ff+fb).
    pub choice: funnelrt_controller::choice::ControllerChoice,
    /// Its feedforward table, if it uses one.
    pub table: Option<std::sync::Arc<funnelrt_shared::table::FeedforwardTable>>,
    /// The reference the law tracks.
    pub reference: funnelrt_shared::reference::Reference<2>,
}

impl BestFiveBarLaw {
    /// Chooses the law for `scenario` and generates its table.
    pub fn of(scenario: &funnelrt_shared::scenario::Scenario) -> Self {
        use funnelrt_shared::scenario::{System, rest_output};
        let System::FiveBar { model, rest, .. } = &scenario.system else {
            panic!("{} is not a five-bar scenario", scenario.name);
        };
        let choice = funnelrt_controller::choice::ControllerChoice::FfFb;
        let options = funnelrt_controller::run_table::FeedforwardOptions::default();
        let table = choice.needs_table().then(|| {
            funnelrt_controller::run_table::table_for_run(scenario, &options)
                .expect("feedforward table")
        });
        Self {
            choice,
            table,
            reference: scenario.reference(rest_output(model, rest)),
        }
    }

    /// A fresh instance of the law, against the scenario's nominal model.
    pub fn build(
        &self,
        scenario: &funnelrt_shared::scenario::Scenario,
    ) -> Box<dyn funnelrt_controller::ControlLaw<5, 2>> {
        let funnelrt_shared::scenario::System::FiveBar { model, .. } = &scenario.system else {
            panic!("{} is not a five-bar scenario", scenario.name);
        };
        funnelrt_controller::choice::control_law(
            self.choice,
            scenario,
            model,
            &self.reference,
            self.table.as_ref(),
            &funnelrt_controller::run_table::FeedforwardOptions::default(),
        )
        .expect("law")
    }
}

/// The longest stretch of the plant's safe input (periods) during the motion that
/// `tests/law_gap.rs` shows the law keeps within the input bound of issue 27, in process
/// (every 250 ms, each followed by a resume). Two-process runs whose load left a longer stretch
/// outside the fault under test are past what any check here covers: the plant ran open loop
/// on a zero input for longer than that because the controller did not run.
pub const SAFE_STRETCH_PERIODS: usize = 40;

/// Writes `line` to the test process's stderr, bypassing the test harness's output capture, so
/// a check left out (machine load, a missing prerequisite) is seen in every run.
pub fn say(line: &str) {
    use std::io::Write;
    let _ = writeln!(std::io::stderr().lock(), "{line}");
}

/// Whether this run is CI's (`CI=true`, set by CI and by `.ci/run`): there a missing
/// prerequisite fails the test instead of skipping it.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| v == "true" || v == "1")
}

/// The one rule for a test (or a check in it) whose prerequisite may be missing: `Ok` runs it;
/// `Err(what is missing)` fails under CI and otherwise skips it with a line on the uncaptured
/// stderr naming the test and what is missing. Returns whether to run it.
pub fn require(test: &str, prerequisite: Result<(), String>) -> bool {
    match prerequisite {
        Ok(()) => true,
        Err(missing) => {
            assert!(
                !in_ci(),
                "{test}: prerequisite missing under CI=true: {missing}"
            );
            say(&format!("SKIPPED {test}: {missing}"));
            false
        }
    }
}

/// A machine-load guard: a check that needs an undisturbed loop runs when `disturbances` is at
/// most `tolerated`; otherwise it is left out with a line on the uncaptured stderr saying how
/// many there were (never silently). Returns whether to run the check.
pub fn load_guard(check: &str, what: &str, disturbances: u64, tolerated: u64) -> bool {
    if disturbances <= tolerated {
        return true;
    }
    say(&format!(
        "NOT ASSERTED {check}: {disturbances} {what} (machine load; up to {tolerated} tolerated)"
    ));
    false
}

/// `python3` can import `modules` (comma-separated), or what is missing and how to install it.
pub fn python_imports(modules: &str) -> Result<(), String> {
    let out = Command::new("python3")
        .args(["-c", &format!("import {modules}")])
        .output()
        .map_err(|e| format!("python3 cannot be started ({e})"))?;
    if out.status.success() {
        Ok(())
    } else {
        let stderr = String::from_utf8_lossy(&out.stderr);
        Err(format!(
            "python3 cannot import {modules} ({}); install with \
             `python3 -m pip install mujoco iceoryx2==0.9.3`",
            stderr.lines().last().unwrap_or("import failed")
        ))
    }
}

/// Runs `funnelrt run SCENARIO --out OUT --services <unique> --wait sleep EXTRA..` and waits
/// (bounded) for it; whether it completed: exit code 0 (completed, funnel held), or exit code 3
/// (completed but left the funnel) with a `summary.json` that agrees (a first exit of the error
/// or a first breach of a level). The caller judges the funnel from the summary.
pub fn run_launcher(scenario: &Path, out: &Path, test: &str, extra: &[&str]) -> bool {
    run_launcher_with(funnelrt_bin(), scenario, out, test, extra)
}

/// [`run_launcher`] with the launcher executable `bin`.
pub fn run_launcher_with(
    bin: &str,
    scenario: &Path,
    out: &Path,
    test: &str,
    extra: &[&str],
) -> bool {
    let prefix = unique_prefix(test);
    let mut args = vec!["--wait", "sleep"];
    args.extend_from_slice(extra);
    let mut run = start_launcher(bin, scenario, out, &prefix, &args);
    // Only bounds a hang: a loaded machine solves the table and runs the processes slower.
    match wait_bounded_code(&mut run, Duration::from_secs(400)) {
        Some(0) => true,
        Some(3) => {
            let summary = json(&out.join("summary.json"));
            let left = !summary["first_exit"].is_null() || !summary["first_breach"].is_null();
            assert!(
                left,
                "exit code 3 but summary.json shows no exit: {summary}"
            );
            true
        }
        _ => false,
    }
}

/// As [`wait_bounded`], returning the exit code (None when killed by a signal or the bound).
pub fn wait_bounded_code(child: &mut Child, limit: Duration) -> Option<i32> {
    let start = Instant::now();
    loop {
        if let Some(status) = child.try_wait().expect("wait for child") {
            return status.code();
        }
        if start.elapsed() > limit {
            let _ = child.kill();
            let _ = child.wait();
            return None;
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Starts `BIN run SCENARIO --out OUT --services PREFIX EXTRA..` without waiting for it.
pub fn start_launcher(
    bin: &str,
    scenario: &Path,
    out: &Path,
    prefix: &str,
    extra: &[&str],
) -> Child {
    let mut args = vec![
        "run",
        scenario.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--services",
        prefix,
    ];
    args.extend_from_slice(extra);
    start(bin, &args)
}

/// The ff+lqr baseline's parameters of a five-bar scenario along `table`, read as the
/// controller reads its feedforward (middle of the hold interval, linear).
pub fn fivebar_lqr_params(
    s: &funnelrt_shared::scenario::Scenario,
    table: &std::sync::Arc<funnelrt_shared::table::FeedforwardTable>,
) -> funnelrt_controller::lqr::LqrParams<5, 2> {
    let funnelrt_shared::scenario::System::FiveBar { model, .. } = &s.system else {
        panic!("five-bar scenario")
    };
    let period = s.control_period();
    funnelrt_controller::lqr::LqrParams::new(
        model,
        table.clone(),
        period,
        funnelrt_controller::feedforward_law::LookupPoint::Middle.offset(period),
        funnelrt_shared::table::Interpolation::Linear,
        &s.control.lqr,
    )
    .unwrap()
}

/// A measure of machine load taken beside a test's processes: a thread of the test process that
/// sleeps a millisecond at a time (SCHED_OTHER, as a monitor or a Python plant runs) and counts
/// the wake-ups that came more than `threshold` late. A process under test cannot cause these
/// (it does not run in the test process), so they are a disturbance to guard a check on when
/// the check needs the same kind of thread to be scheduled in time.
pub struct HoldOffProbe {
    stop: std::sync::Arc<std::sync::atomic::AtomicBool>,
    thread: std::thread::JoinHandle<(u64, Duration)>,
}

impl HoldOffProbe {
    /// Starts the probe.
    pub fn start(threshold: Duration) -> Self {
        use std::sync::atomic::Ordering;
        let stop = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
        let flag = stop.clone();
        let thread = std::thread::spawn(move || {
            let (mut held_off, mut longest) = (0, Duration::ZERO);
            while !flag.load(Ordering::Relaxed) {
                let before = Instant::now();
                std::thread::sleep(Duration::from_millis(1));
                let gap = before.elapsed();
                longest = longest.max(gap);
                if gap > threshold {
                    held_off += 1;
                }
            }
            (held_off, longest)
        });
        Self { stop, thread }
    }

    /// Stops the probe: how many wake-ups came later than the threshold, and the longest gap.
    pub fn finish(self) -> (u64, Duration) {
        self.stop.store(true, std::sync::atomic::Ordering::Relaxed);
        self.thread.join().expect("the probe thread")
    }
}

/// Waits (bounded, 120 s) until the controller's telemetry on `prefix` answers a plant state
/// with plant time ≥ `t` s: the run's own progress, for a fault that must come after the
/// controller and the plant have met (a fixed sleep comes too early when setup is slow on a
/// loaded machine: the feedforward solve alone takes seconds).
pub fn wait_for_plant_time(prefix: &str, t: f64) {
    use funnelrt_shared::msg::ControllerTelemetry;
    use funnelrt_shared::services;
    let node = services::create_node("test_progress").unwrap();
    let until = Instant::now() + Duration::from_secs(120);
    let telemetry = loop {
        if let Ok(rx) = services::Latest::<ControllerTelemetry>::open_existing(&node, prefix) {
            break rx;
        }
        assert!(Instant::now() < until, "the run's telemetry never appeared");
        std::thread::sleep(Duration::from_millis(20));
    };
    loop {
        if let Ok(Some(m)) = telemetry.newest()
            && m.t.as_secs_f64() >= t
        {
            return;
        }
        assert!(Instant::now() < until, "the run never reached t = {t} s");
        std::thread::sleep(Duration::from_millis(1));
    }
}

/// The simulated five-bar plant of `scenario` at its initial state (`plant.initial`: at rest
/// with a tip offset, not on the table's initial state) and the scenario's timing.
pub fn fivebar_plant_at_start(
    scenario: &funnelrt_shared::scenario::Scenario,
) -> (
    funnelrt_plant::SimulatedPlant<funnelrt_shared::model::fivebar::FiveBar, 5, 2, 2>,
    funnelrt_shared::timing::Timing,
) {
    let funnelrt_shared::scenario::System::FiveBar { model, plant, rest } = scenario.system.clone()
    else {
        panic!("{}: not a five-bar scenario", scenario.path.display())
    };
    let (q, v) = funnelrt_plant::initial::fivebar_initial(
        &model,
        &plant,
        &rest,
        &scenario.plant.initial,
        None,
    )
    .unwrap();
    let timing = funnelrt_shared::timing::Timing::of(scenario);
    let plant = funnelrt_plant::SimulatedPlant::new(
        plant,
        &funnelrt_plant::PlantConfig::from_spec(&scenario.plant),
        funnelrt_plant::PlantState { t: timing.t0, q, v },
    )
    .unwrap();
    (plant, timing)
}
