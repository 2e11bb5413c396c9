//! Outages the loop survives (`docs/faults.md`), with the real launcher and processes over
//! iceoryx2: the plant or the controller is paused (SIGSTOP, SIGCONT 200 ms later) about 4 s
//! into a 10 s B-mismatch `funnelrt run`, the pause triggered by the run's own progress (the
//! plant time in the controller's telemetry), not by a fixed sleep. Afterwards the law resumes
//! from the state it is given (filters restarted bumpless, nothing integrated across the gap):
//! the input stays small from the pause on, the funnel holds and the run exits 0 (the funnel
//! asserted only on a loop not otherwise disturbed, `common::load_guard`).
//!
//! The input bound is checked from the pause on, not before: on a loaded machine with
//! `--no-rt` the loop also sees short gaps of its own during the reference's motion (1–2 s),
//! whose first resumed sample has been measured at up to 1.5 N·m (`docs/faults.md` §5).
//! Longer pauses (500 ms, 1 s) leave the prescribed funnel during the pause itself; the law
//! re-plans its reference at the resume and keeps the loop, with a suspended interval reported
//! and exit code 3, within the goal's 0.5 N·m where nothing but the pause disturbed the loop
//! (`docs/faults.md` §5).
//! A controller or a plant killed 2 s in still leaves the run's recording and the kill's time,
//! and the launcher says which log it rebuilt run.csv from.

mod common;

use std::path::{Path, PathBuf};
use std::process::Child;
use std::time::{Duration, Instant};

use funnelrt_shared::msg::PlantStatus;

/// The largest ‖u‖ (N·m) the resumed loop may command at any step from the pause on (the
/// loop's ordinary inputs on B-mismatch at rest stay below 0.1 N·m; before the resume existed
/// a 200 ms pause gave 1078 N·m).
const MAX_INPUT: f64 = 0.5;

/// The largest ‖u‖ (N·m) asserted from a 500 ms or 1 s pause on: the goal's [`MAX_INPUT`].
/// In process the re-planned reference with the widening chosen again on the plan takes
/// 0.12–0.22 N·m (`tests/law_gap.rs`); with the old widening 0.93–1.03 N·m, before the plan
/// 5.3 N·m and a lost loop.
const REPLANNED_INPUT: f64 = MAX_INPUT;

/// When the pause starts: this plant time (s) answered by the controller.
const PAUSE_AT: f64 = 4.0;

/// One run at a time: each is a real-time pair of processes.
static ONE_AT_A_TIME: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Which process is paused.
#[derive(Clone, Copy, Debug)]
enum Paused {
    Plant,
    Controller,
}

impl Paused {
    fn subcommand(self) -> &'static str {
        match self {
            Self::Plant => "plant",
            Self::Controller => "controller",
        }
    }

    /// The controller's stale cycles a pause of `pause_ms` causes by itself: one per period of
    /// a paused plant, none of a paused controller (it counts no cycles while stopped).
    fn own_stale_cycles(self, pause_ms: u64) -> u64 {
        match self {
            Self::Plant => pause_ms,
            Self::Controller => 0,
        }
    }
}

/// The pid of the launcher's child running `subcommand` (`funnelrt plant` or `funnelrt
/// controller`), from /proc, waiting for it at most 60 s.
fn child_running(launcher: &Child, subcommand: &str) -> i32 {
    let children = format!("/proc/{0}/task/{0}/children", launcher.id());
    let until = Instant::now() + Duration::from_secs(60);
    loop {
        let pids = std::fs::read_to_string(&children).unwrap_or_default();
        for pid in pids.split_whitespace() {
            let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).unwrap_or_default();
            let args: Vec<&[u8]> = cmdline.split(|b| *b == 0).collect();
            if args.get(1) == Some(&subcommand.as_bytes()) {
                return pid.parse().unwrap();
            }
        }
        assert!(Instant::now() < until, "no `{subcommand}` child appeared");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// What a paused run left: its exit code, summary and recording directory.
struct Outage {
    code: Option<i32>,
    /// The controller's stale cycles (the pause's own and the machine load's).
    stale_cycles: u64,
    /// The states the plant computed more than its input timeout behind its grid and did not publish
    /// (`superseded_states` in plant.json: a paused plant's catch-up, and the load's hold-offs).
    superseded: u64,
    summary: serde_json::Value,
    out: PathBuf,
}

/// Starts a `horizon` s B-mismatch `funnelrt run` with ff+fb (`--no-rt`) for `test`: the
/// launcher, its output directory and its service prefix.
fn start_run(test: &str, horizon: f64) -> (Child, PathBuf, String) {
    let dir = common::out_dir(test);
    let scenario = common::with_horizon("b-mismatch.toml", horizon, &dir);
    let out = dir.join("out");
    let prefix = common::unique_prefix(test);
    let run = common::start_launcher(
        common::funnelrt_bin(),
        &scenario,
        &out,
        &prefix,
        &["--controller", "ff+fb", "--no-rt", "--wait", "sleep"],
    );
    (run, out, prefix)
}

/// A 10 s B-mismatch run with ff+fb whose `paused` process is stopped for `pause_ms` at
/// plant time [`PAUSE_AT`].
fn run_with_pause(test: &str, paused: Paused, pause_ms: u64) -> Outage {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut run, out, prefix) = start_run(test, 10.0);
    let pid = child_running(&run, paused.subcommand());
    common::wait_for_plant_time(&prefix, PAUSE_AT);
    // SAFETY: plain syscalls on a child of the launcher this test started.
    unsafe { libc::kill(pid, libc::SIGSTOP) };
    std::thread::sleep(Duration::from_millis(pause_ms));
    unsafe { libc::kill(pid, libc::SIGCONT) };
    let code = common::wait_bounded_code(&mut run, Duration::from_secs(180));
    let summary = common::json(&out.join("summary.json"));
    let controller = common::json(&out.join("controller.json"));
    println!(
        "{paused:?} paused {pause_ms} ms at t = {PAUSE_AT} s: exit {:?}, max ‖u‖ {}, max ‖e‖ {}, \
         min margin {}, first exit {}, suspended {}, resumes {}, stale cycles {}, deadline \
         misses {}",
        code,
        summary["max_u"],
        summary["max_e"],
        summary["min_margin"],
        summary["first_exit"],
        summary["funnel_suspended"],
        controller["resumes"],
        controller["stale_cycles"],
        controller["deadline_misses"],
    );
    assert_eq!(summary["completed"], true, "the paused run completed");
    let plant = common::json(&out.join("plant.json"));
    Outage {
        code,
        stale_cycles: controller["stale_cycles"].as_u64().unwrap(),
        superseded: plant["superseded_states"].as_u64().unwrap(),
        summary,
        out,
    }
}

/// Asserts the exit code agrees with the summary (0 held, 3 left); whether the run left.
fn exit_code_says_the_verdict(o: &Outage) -> bool {
    let left = o.summary["first_exit"].is_number();
    assert_eq!(
        o.code,
        Some(if left { 3 } else { 0 }),
        "the exit code says the verdict"
    );
    left
}

fn figure(summary: &serde_json::Value, name: &str) -> f64 {
    summary[name]
        .as_f64()
        .unwrap_or_else(|| panic!("summary.json {name} = {}", summary[name]))
}

/// max ‖u‖ over the samples of run.csv from `t0` on.
fn max_input_from(out: &Path, t0: f64) -> f64 {
    let (max, _, _) = max_input_outside(out, t0, &[]);
    println!("max ‖u‖ from t = {t0} s on: {max:.4} N·m");
    max
}

/// A hold-off of the machine's load as the law sees it: at least this many plant periods
/// between two states the controller answered (each such gap is a resume of its own, with a
/// first sample of up to 1.57 N·m measured after a 13-period one, `docs/faults.md` §5).
const LOAD_GAP_PERIODS: u64 = 8;

/// How long after a load gap the samples are left out of the input bound (s).
const AFTER_LOAD_GAP_S: f64 = 0.02;

/// The plant times (s) of a pause of `pause_ms` and its catch-up: from [`PAUSE_AT`] to the
/// pause's end plus 50 ms. What happens outside it is the load's, not the pause's.
fn pause_window(pause_ms: u64) -> std::ops::RangeInclusive<f64> {
    PAUSE_AT..=PAUSE_AT + pause_ms as f64 / 1e3 + 0.05
}

/// The plant times (s) of the states the controller answered right after a gap of at least
/// [`LOAD_GAP_PERIODS`] periods outside the pause's own window (plant time [`PAUSE_AT`] to
/// its end plus 50 ms of catch-up), from `controller.csv`: gaps of the load, which the pause
/// cannot make.
fn load_gaps(out: &Path, pause_ms: u64) -> Vec<f64> {
    let (header, rows) = common::csv(&out.join("controller.csv"));
    let seq = common::column(&header, &rows, "state_seq");
    let t = common::column(&header, &rows, "state_t_ns");
    let answered: Vec<(u64, f64)> = seq
        .iter()
        .zip(&t)
        .filter(|(s, _)| !s.is_empty())
        .map(|(s, t)| (s.parse().unwrap(), t.parse::<f64>().unwrap() / 1e9))
        .collect();
    let window = pause_window(pause_ms);
    answered
        .windows(2)
        .filter(|w| w[1].0 >= w[0].0 + LOAD_GAP_PERIODS && !window.contains(&w[1].1))
        .map(|w| w[1].1)
        .collect()
}

/// The longest run of consecutive plant steps on the safe input ([`PlantStatus::SAFE_INPUT`]
/// of `plant.csv`) outside the pause's own window (plant time [`PAUSE_AT`] to its end plus
/// 50 ms): a controller the load kept from answering, which the pause cannot cause.
fn longest_safe_stretch(out: &Path, pause_ms: u64) -> usize {
    let (header, rows) = common::csv(&out.join("plant.csv"));
    let t = common::column(&header, &rows, "t_ns");
    let status = common::column(&header, &rows, "status");
    let window = pause_window(pause_ms);
    let (mut run, mut longest) = (0, 0);
    for (t, status) in t.iter().zip(status) {
        let t = t.parse::<f64>().unwrap() / 1e9;
        let status = PlantStatus(status.parse().unwrap());
        if status.contains(PlantStatus::SAFE_INPUT) && !window.contains(&t) {
            run += 1;
            longest = longest.max(run);
        } else {
            run = 0;
        }
    }
    longest
}

/// max ‖u‖ over the samples of run.csv from `t0` on that are not within [`AFTER_LOAD_GAP_S`]
/// after one of `gaps`; also how many samples were left out and their max ‖u‖.
fn max_input_outside(out: &Path, t0: f64, gaps: &[f64]) -> (f64, usize, f64) {
    let (header, rows) = common::csv(&out.join("run.csv"));
    let t = common::column(&header, &rows, "t");
    let u1 = common::column(&header, &rows, "u1");
    let u2 = common::column(&header, &rows, "u2");
    let (mut max, mut left_out, mut max_left_out) = (0.0f64, 0, 0.0f64);
    for ((t, a), b) in t.iter().zip(u1).zip(u2) {
        let (t, a, b): (f64, f64, f64) =
            (t.parse().unwrap(), a.parse().unwrap(), b.parse().unwrap());
        if t < t0 {
            continue;
        }
        let u = a.hypot(b);
        if gaps
            .iter()
            .any(|g| (*g..=g + AFTER_LOAD_GAP_S).contains(&t))
        {
            left_out += 1;
            max_left_out = max_left_out.max(u);
        } else {
            max = max.max(u);
        }
    }
    (max, left_out, max_left_out)
}

/// Asserts ‖u‖ ≤ `bound` throughout the run (the goal of issue 27) at every sample but the
/// [`AFTER_LOAD_GAP_S`] after each hold-off of the load outside the pause's window
/// ([`load_gaps`]): the motion before the pause with the load's short gaps, the pause's own
/// resume and the whole re-entry are checked on a loaded machine too, and what the load's
/// hold-offs did is said, not asserted. Before, the bound was asserted only on runs with at
/// most 20 stale cycles beyond the pause's own, which under load (hundreds of them) was never,
/// and then only from the pause on: gaps of 2–3 periods during the motion commanded up to
/// 1.22 N·m for one step until the observers were made independent of the step
/// (`docs/faults.md` §1).
///
/// Asserted where the load left the plant on its safe input for at most
/// [`common::SAFE_STRETCH_PERIODS`] periods at a time outside the pause's window
/// ([`longest_safe_stretch`]), the stretch `tests/law_gap.rs` shows the law keeps within the
/// bound: a controller starved for longer (69 and 107 periods in two runs beside a 10 kHz
/// SCHED_FIFO benchmark and three builds, load average 10–11) left the plant open loop on a zero
/// input during the motion, and the loop was lost before or after the pause whatever the law.
fn input_bounded_but_after_load_gaps(test: &str, out: &Path, pause_ms: u64, bound: f64) {
    let stretch = longest_safe_stretch(out, pause_ms);
    if !common::load_guard(
        &format!("{test}: the input bound"),
        "periods of the plant's longest safe-input stretch outside the pause",
        stretch as u64,
        common::SAFE_STRETCH_PERIODS as u64,
    ) {
        return;
    }
    let gaps = load_gaps(out, pause_ms);
    let (max_u, left_out, max_left_out) = max_input_outside(out, 0.0, &gaps);
    common::say(&format!(
        "{test}: max ‖u‖ over the whole run {max_u:.3} N·m, leaving out {left_out} samples \
         after {} load gaps of ≥ {LOAD_GAP_PERIODS} periods outside the pause (max ‖u‖ there \
         {max_left_out:.3} N·m)",
        gaps.len()
    ));
    assert!(
        max_u <= bound,
        "‖u‖ {max_u} above {bound} N·m in the run, outside the load's gaps"
    );
}

/// A short pause: the input stays below [`MAX_INPUT`] throughout the run but right after the
/// load's own hold-offs ([`input_bounded_but_after_load_gaps`]), the exit code agrees
/// with the summary (0 held, 3 left), and on a loop undisturbed but for the pause the funnel
/// holds (the law may still re-open its own funnel where a higher level was outside at the
/// resume; that is reported). Under load (more stale cycles than the pause's own plus 20) the
/// funnel check is left out and said so: one such run left it by 4 % (min margin −0.04).
fn holds(test: &str, paused: Paused, pause_ms: u64) {
    let o = run_with_pause(test, paused, pause_ms);
    max_input_from(&o.out, PAUSE_AT);
    // A hold-off of 18 periods after a 200 ms pause gave one resumed sample of 1.70 N·m (when
    // the plant superseded a state as soon as it was a period behind): the samples after such
    // load gaps are left out of the bound, and said.
    input_bounded_but_after_load_gaps(test, &o.out, pause_ms, MAX_INPUT);
    exit_code_says_the_verdict(&o);
    // The funnel itself needs a loop undisturbed but for the pause: its own periods plus a few.
    if common::load_guard(
        &format!("hil_outage: the funnel held after a {pause_ms} ms pause"),
        "stale cycles",
        o.stale_cycles,
        pause_ms + 20,
    ) {
        assert!(
            figure(&o.summary, "min_margin") > 0.0,
            "the funnel was left"
        );
    }
}

#[test]
fn a_plant_paused_200_ms_resumes_with_a_small_input_and_the_funnel_held() {
    holds("outage_plant_200", Paused::Plant, 200);
}

#[test]
fn a_controller_paused_200_ms_resumes_with_a_small_input_and_the_funnel_held() {
    holds("outage_controller_200", Paused::Controller, 200);
}

/// A long pause, whose safe input lets the error leave the prescribed funnel before the
/// resume: the exit code says the verdict (3: it left the funnel), and on a loop undisturbed but
/// for the pause (stale cycles at most the pause's own, [`Paused::own_stale_cycles`], plus 20)
/// the loop is kept (max ‖e‖ a few
/// centimetres, not the metre of a lost loop), the re-planned interval is reported in
/// `summary.json` and the input stays within [`REPLANNED_INPUT`] throughout the run. Under load
/// those are left out and said so, but for the input bound outside the load's own hold-offs
/// ([`input_bounded_but_after_load_gaps`]), which is asserted whatever the load (hundreds of stale cycles of the load's own at a load average
/// of 10; the runs measured there are in `docs/faults.md` §5).
fn reenters(test: &str, paused: Paused, pause_ms: u64) -> Outage {
    let o = run_with_pause(test, paused, pause_ms);
    let left = exit_code_says_the_verdict(&o);
    let max_u = max_input_from(&o.out, PAUSE_AT);
    input_bounded_but_after_load_gaps(test, &o.out, pause_ms, REPLANNED_INPUT);
    common::say(&format!(
        "{test}: max ‖u‖ from {PAUSE_AT} s on {max_u:.3} N·m, max ‖e‖ {} m, {} stale cycles \
         (the pause's own {})",
        o.summary["max_e"],
        o.stale_cycles,
        paused.own_stale_cycles(pause_ms)
    ));
    if !common::load_guard(
        &format!(
            "hil_outage: the loop kept (max ‖e‖ < 0.1 m, a suspended interval) after a {pause_ms} ms \
             pause"
        ),
        "stale cycles",
        o.stale_cycles,
        paused.own_stale_cycles(pause_ms) + 20,
    ) {
        return o;
    }
    let max_e = figure(&o.summary, "max_e");
    assert!(max_e < 0.1, "the loop was lost: max ‖e‖ {max_e} m");
    let suspended = o.summary["funnel_suspended"]
        .as_array()
        .expect("summary.json funnel_suspended");
    assert!(
        suspended
            .iter()
            .any(|i| i["from_s"].as_f64().unwrap() >= PAUSE_AT),
        "no suspended interval after the pause: {suspended:?}"
    );
    assert!(left, "the error left the funnel during the pause");
    assert!(
        max_u <= REPLANNED_INPUT,
        "‖u‖ {max_u} above {REPLANNED_INPUT} N·m"
    );
    o
}

#[test]
fn a_plant_paused_500_ms_is_replanned_and_keeps_the_loop() {
    reenters("outage_plant_500", Paused::Plant, 500);
}

#[test]
fn a_controller_paused_500_ms_is_replanned_and_keeps_the_loop() {
    reenters("outage_controller_500", Paused::Controller, 500);
}

/// A 1 s pause through both processes, checked as [`reenters`] checks the 500 ms ones (the loop
/// kept where nothing but the pause disturbed it), and, whatever the load: the law re-plans
/// only on a state measured after the pause (the first suspended interval starts at or after
/// the plant time the pause ended at, [`PAUSE_AT`] + 1 s at the earliest), and a paused plant
/// publishes none of the states it computes while catching up but the last few within its
/// input timeout (`superseded_states` in plant.json at least 990). Before the plant withheld them, its catch-up of
/// 1000 periods streamed in over many controller cycles, the plan was made from a state of the
/// catch-up (4.459 s) and the loop was lost in 4 of 7 runs (`docs/faults.md` §5).
fn reenters_after_the_pause(test: &str, paused: Paused) {
    let o = reenters(test, paused, 1000);
    let suspended = o.summary["funnel_suspended"]
        .as_array()
        .expect("summary.json funnel_suspended");
    let after = PAUSE_AT + 1.0 - 0.002;
    if let Some(first) = suspended
        .iter()
        .map(|i| i["from_s"].as_f64().unwrap())
        .find(|from| *from >= PAUSE_AT)
    {
        assert!(
            first >= after,
            "the law re-planned at {first} s, before the pause ended (≥ {after} s)"
        );
    }
    if let Paused::Plant = paused {
        assert!(
            o.superseded >= 990,
            "the plant published {} of its 1000 catch-up states",
            1000u64.saturating_sub(o.superseded)
        );
    }
}

#[test]
fn a_plant_paused_1_s_replans_after_its_catch_up_and_keeps_the_loop() {
    reenters_after_the_pause("outage_plant_1000", Paused::Plant);
}

#[test]
fn a_controller_paused_1_s_replans_after_the_pause_and_keeps_the_loop() {
    reenters_after_the_pause("outage_controller_1000", Paused::Controller);
}

/// What a run whose process was SIGKILLed left: the launcher's stderr, the output directory.
struct Killed {
    said: String,
    out: PathBuf,
}

/// A 4 s B-mismatch ff+fb run whose `role` process is SIGKILLed once the controller answered
/// plant time 2 s, checked as every kill is ([`recorded_without`] the killed process's
/// `absent` files).
fn killed_2_s_in(test: &str, role: Paused, absent: [&str; 2]) -> Killed {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = common::out_dir(test);
    let scenario = common::with_horizon("b-mismatch.toml", 4.0, &dir);
    let out = dir.join("out");
    let prefix = common::unique_prefix(test);
    let stderr = dir.join("stderr.txt");
    let stdout = dir.join("stdout.txt");
    let mut run = std::process::Command::new(common::funnelrt_bin())
        .arg("run")
        .arg(&scenario)
        .arg("--out")
        .arg(&out)
        .args(["--services", &prefix, "--controller", "ff+fb", "--no-rt"])
        .stdin(std::process::Stdio::null())
        .stderr(std::fs::File::create(&stderr).unwrap())
        .stdout(std::fs::File::create(&stdout).unwrap())
        .spawn()
        .unwrap();
    let pid = child_running(&run, role.subcommand());
    common::wait_for_plant_time(&prefix, 2.0);
    // SAFETY: plain syscall on a child of the launcher this test started.
    unsafe { libc::kill(pid, libc::SIGKILL) };
    let code = common::wait_bounded_code(&mut run, Duration::from_secs(120));
    let said = std::fs::read_to_string(&stderr).unwrap();
    println!("exit {code:?}; launcher said:\n{said}");
    recorded_without(code, &out, &stdout, absent);
    Killed { said, out }
}

/// SIGKILL of the controller 2 s into the run: the launcher names the kill with the run's time
/// (not t = 0), still writes run.csv, summary.json, timing.json and plot.svg from the plant's
/// log, says which log it used, and exits 1 (the run did not complete).
#[test]
fn a_killed_controller_still_leaves_the_recording_and_the_kill_time() {
    let Killed { said, out } = killed_2_s_in(
        "outage_controller_kill",
        Paused::Controller,
        ["controller.csv", "controller.json"],
    );
    assert!(
        said.contains("run.csv from plant.csv"),
        "the source is named"
    );
    let t = kill_time(&said, "controller");
    assert!(
        t >= 1.9,
        "the kill dated at t = {t} s, after 2 s of the run"
    );
    let summary = common::json(&out.join("summary.json"));
    assert_eq!(summary["completed"], false);
    assert!(
        summary["samples"].as_u64().unwrap() > 1900,
        "{}",
        summary["samples"]
    );
}

/// The checks every kill shares: exit 1 (not completed), run.csv, summary.json, timing.json and
/// plot.svg written, none of the killed process's `absent` files, and the "wrote" line
/// listing only the files that exist.
fn recorded_without(code: Option<i32>, out: &Path, stdout: &Path, absent: [&str; 2]) {
    assert_eq!(
        code,
        Some(1),
        "a run with a killed process did not complete"
    );
    for file in ["run.csv", "summary.json", "timing.json", "plot.svg"] {
        assert!(out.join(file).exists(), "{file} missing after the kill");
    }
    let printed = std::fs::read_to_string(stdout).unwrap();
    let wrote = printed
        .lines()
        .find(|l| l.starts_with("wrote "))
        .expect("the files written are listed");
    for file in absent {
        assert!(!out.join(file).exists(), "the killed process wrote {file}");
        assert!(
            !wrote.contains(file),
            "only the files written are listed: {wrote}"
        );
    }
}

/// The kill's plant time from the launcher's line "`role` killed by SIGKILL at t = 2.00 s".
fn kill_time(said: &str, role: &str) -> f64 {
    let line = said
        .lines()
        .find(|l| l.contains(&format!("{role} killed by SIGKILL at t = ")))
        .unwrap_or_else(|| panic!("the {role}'s kill is not named:\n{said}"));
    line.split("at t = ")
        .nth(1)
        .and_then(|r| r.split(' ').next())
        .and_then(|v| v.parse().ok())
        .unwrap_or_else(|| panic!("no time in {line}"))
}

/// SIGKILL of the plant 2 s into the run: the plant leaves no plant.csv, so the launcher
/// rebuilds run.csv from the states the controller measured and says so; it names the kill
/// with the run's time, lists only the files that exist, words the failure without Rust debug
/// forms, and exits 1 (the run did not complete).
#[test]
fn a_killed_plant_leaves_a_recording_rebuilt_from_the_controller_and_says_so() {
    let Killed { said, out } = killed_2_s_in(
        "outage_plant_kill",
        Paused::Plant,
        ["plant.csv", "plant.json"],
    );
    assert!(
        said.contains("no plant.csv; run.csv from controller.csv"),
        "the source of run.csv is named"
    );
    let t = kill_time(&said, "plant");
    assert!(
        (1.9..3.0).contains(&t),
        "the kill dated at t = {t} s, 2 s into the run"
    );
    let summary = common::json(&out.join("summary.json"));
    assert_eq!(summary["completed"], false);
    let error = summary["error"].as_str().expect("the failure is said");
    assert!(
        error.contains("plant killed by SIGKILL") && !error.contains("plant.json"),
        "the failure names the kill and only the reports that exist: {error}"
    );
    for debug in ["Some(", "None", "{ "] {
        assert!(!error.contains(debug), "Rust debug form in: {error}");
        assert!(!said.contains(debug), "Rust debug form in:\n{said}");
    }
    // One row per state the controller answered (under load it skips some: it takes the
    // newest), up to the kill.
    let controller = common::json(&out.join("controller.json"));
    let samples = summary["samples"].as_u64().unwrap();
    assert_eq!(
        Some(samples),
        controller["law_cycles"].as_u64(),
        "one run.csv row per state the controller answered"
    );
    assert!(samples > 1000, "{samples} samples rebuilt from 2 s");
    let (header, rows) = common::csv(&out.join("run.csv"));
    let times: Vec<f64> = common::column(&header, &rows, "t")
        .iter()
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        times.windows(2).all(|w| w[1] > w[0]),
        "run.csv rebuilt in time order"
    );
    assert!(
        (times[times.len() - 1] - t).abs() < 0.1,
        "run.csv ends at the kill: {} against t = {t} s",
        times[times.len() - 1]
    );
}

/// Whether process `pid` still runs (a zombie waiting for its reaper has ended).
fn running(pid: &str) -> bool {
    std::fs::read_to_string(format!("/proc/{pid}/stat"))
        .ok()
        .and_then(|stat| {
            let state = stat
                .rsplit(')')
                .next()?
                .split_whitespace()
                .next()?
                .to_owned();
            Some(state != "Z" && state != "X")
        })
        .unwrap_or(false)
}

/// SIGKILL of the launcher itself 1 s into a run: its controller and plant get SIGTERM from
/// the kernel (parent-death signal) and end, each still writing its own report. Measured time
/// to the last one's end is printed; the bound asserted, 5 s, is the loaded machine's (the goal
/// is 1 s, `docs/faults.md` §4). The horizon, 20 s, is long enough that children left running
/// (as before the parent-death signal) would outlive that bound by far.
#[test]
fn a_killed_launcher_leaves_no_process_behind() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let (mut run, out, prefix) = start_run("outage_launcher_kill", 20.0);
    let pids = [
        child_running(&run, Paused::Controller.subcommand()),
        child_running(&run, Paused::Plant.subcommand()),
    ]
    .map(|p| p.to_string());
    common::wait_for_plant_time(&prefix, 1.0);
    let killed = Instant::now();
    common::signal(&run, libc::SIGKILL);
    let _ = run.wait();
    while pids.iter().any(|p| running(p)) {
        assert!(
            killed.elapsed() < Duration::from_secs(5),
            "the launcher's children outlived it by 5 s"
        );
        std::thread::sleep(Duration::from_millis(5));
    }
    println!(
        "launcher SIGKILLed: its controller and plant ended {:.0} ms later",
        killed.elapsed().as_secs_f64() * 1e3
    );
    for report in ["controller.json", "plant.json"] {
        let r = common::json(&out.join(report));
        assert_eq!(r["end_reason"], "termination signal", "{report}");
    }
}
