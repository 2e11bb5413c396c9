//! What a run leaves behind: the machine description, `target/bench/latency.json`, the goal
//! ratios of issue 6 computed from this run's rows, and the dated row set appended to
//! `BENCHMARKS.md`.

use std::fmt::Write as _;
use std::path::Path;

use crate::stats::{Row, fmt_ns};

/// The facts of the machine that decide what the numbers can be.
pub struct Machine {
    /// CPU model name.
    pub cpu: String,
    /// Online cores.
    pub cores: usize,
    /// `uname -r`.
    pub release: String,
    /// `uname -v` (carries PREEMPT, PREEMPT_DYNAMIC or PREEMPT_RT).
    pub version: String,
    /// Preemption model as far as it can be read.
    pub preemption: String,
    /// Whether /proc/cpuinfo flags a hypervisor.
    pub virtualized: bool,
    /// RT throttling `sched_rt_runtime_us/sched_rt_period_us`.
    pub rt_throttle: String,
    /// 1-minute load average when the run started (other users of the machine).
    pub loadavg: String,
}

fn read(path: &str) -> Option<String> {
    std::fs::read_to_string(path)
        .ok()
        .map(|s| s.trim().to_string())
}

fn uname() -> (String, String) {
    // SAFETY: uname fills a zeroed struct; the fields are NUL-terminated.
    unsafe {
        let mut u: libc::utsname = std::mem::zeroed();
        libc::uname(&mut u);
        let s = |f: &[libc::c_char]| {
            std::ffi::CStr::from_ptr(f.as_ptr())
                .to_string_lossy()
                .into_owned()
        };
        (s(&u.release), s(&u.version))
    }
}

impl Machine {
    /// Reads the description from /proc, /sys and uname.
    pub fn describe() -> Self {
        let cpuinfo = read("/proc/cpuinfo").unwrap_or_default();
        let cpu = cpuinfo
            .lines()
            .find_map(|l| {
                l.strip_prefix("model name")
                    .and_then(|r| r.split_once(':'))
                    .map(|(_, v)| v.trim().to_string())
            })
            .unwrap_or_else(|| "unknown".into());
        let virtualized = cpuinfo
            .lines()
            .any(|l| l.starts_with("flags") && l.split_whitespace().any(|f| f == "hypervisor"));
        // SAFETY: a plain query.
        let cores = unsafe { libc::sysconf(libc::_SC_NPROCESSORS_ONLN) }.max(1) as usize;
        let (release, version) = uname();
        let realtime = read("/sys/kernel/realtime");
        let dynamic = read("/sys/kernel/debug/sched/preempt");
        let preemption = match (realtime.as_deref(), dynamic) {
            (Some("1"), _) => "PREEMPT_RT (/sys/kernel/realtime = 1)".to_string(),
            (_, Some(d)) => format!("not PREEMPT_RT; dynamic preemption {d}"),
            _ if version.contains("PREEMPT_RT") => "PREEMPT_RT (uname -v)".to_string(),
            _ => format!(
                "not PREEMPT_RT (/sys/kernel/realtime {}; uname -v says {})",
                realtime.map_or("absent".into(), |r| format!("= {r}")),
                ["PREEMPT_DYNAMIC", "PREEMPT", "voluntary"]
                    .iter()
                    .find(|k| version.contains(*k))
                    .unwrap_or(&"no preemption model")
            ),
        };
        let rt_throttle = format!(
            "{}/{} µs",
            read("/proc/sys/kernel/sched_rt_runtime_us").unwrap_or("?".into()),
            read("/proc/sys/kernel/sched_rt_period_us").unwrap_or("?".into())
        );
        let loadavg = read("/proc/loadavg")
            .and_then(|l| l.split_whitespace().next().map(str::to_string))
            .unwrap_or_default();
        Self {
            cpu,
            cores,
            release,
            version,
            preemption,
            virtualized,
            rt_throttle,
            loadavg,
        }
    }

    /// One paragraph for BENCHMARKS.md and the console.
    pub fn line(&self) -> String {
        format!(
            "CPU {} ({} cores{}), kernel {} `{}`, {}, RT throttling {}, load average at start {}",
            self.cpu,
            self.cores,
            if self.virtualized {
                ", virtual machine"
            } else {
                ""
            },
            self.release,
            self.version,
            self.preemption,
            self.rt_throttle,
            self.loadavg
        )
    }
}

/// One goal of issue 6, evaluated on this run.
pub struct Goal {
    /// What is asked.
    pub what: String,
    /// What was measured (the ratio and its parts).
    pub measured: String,
    /// How it came out.
    pub verdict: Verdict,
}

/// How one goal came out in this run.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Verdict {
    /// Asked and measured: met.
    Met,
    /// Asked and measured: not met.
    NotMet,
    /// A row it needs is missing, or the run was too short to judge.
    NotEvaluable,
    /// A figure the issue asks to report beside the goals, with nothing to meet.
    Reported,
}

impl Verdict {
    /// Met or not met.
    pub fn of(met: bool) -> Self {
        if met { Self::Met } else { Self::NotMet }
    }

    /// The word printed beside the goal.
    pub fn mark(self) -> &'static str {
        match self {
            Self::Met => "met",
            Self::NotMet => "NOT met",
            Self::NotEvaluable => "n/a",
            Self::Reported => "report",
        }
    }
}

fn find<'a>(rows: &'a [Row], name: &str) -> Option<&'a Row> {
    rows.iter().find(|r| r.name == name)
}

fn ratio_goal(
    rows: &[Row],
    what: &str,
    num: (&str, f64),
    den: (&str, f64),
    ok: impl Fn(f64) -> bool,
) -> Goal {
    let get = |(n, q): (&str, f64)| find(rows, n).map(|r| r.q(q) as f64);
    match (get(num), get(den)) {
        (Some(a), Some(b)) if b > 0.0 => Goal {
            what: what.into(),
            measured: format!(
                "{}x ({} {} / {} {})",
                fmt_ratio(a / b),
                num.0,
                fmt_ns(a as u64),
                den.0,
                fmt_ns(b as u64)
            ),
            verdict: Verdict::of(ok(a / b)),
        },
        _ => Goal {
            what: what.into(),
            measured: format!("not evaluable: {} or {} missing", num.0, den.0),
            verdict: Verdict::NotEvaluable,
        },
    }
}

/// A ratio the issue asks to report, not to meet.
fn reported(goal: Goal) -> Goal {
    match goal.verdict {
        Verdict::NotEvaluable => goal,
        _ => Goal {
            verdict: Verdict::Reported,
            ..goal
        },
    }
}

/// Two decimals, or two significant digits below 0.1 (a ratio of 0.0048 is not "0.00").
fn fmt_ratio(r: f64) -> String {
    if r >= 0.1 {
        format!("{r:.2}")
    } else {
        format!("{r:.2e}")
    }
}

fn extra_u64(r: &Row, key: &str) -> u64 {
    r.extra.get(key).and_then(|v| v.as_u64()).unwrap_or(0)
}

/// The goals of issue 6 from this run's rows. `quick` notes that the zero-miss goal asks for
/// 60 s, which only the full run measures.
pub fn goals(rows: &[Row], quick: bool) -> Vec<Goal> {
    let (p50, p99, p999) = (0.5, 0.99, 0.999);
    let fs = "rtt_funnelrt_spin";
    let mut g = vec![
        ratio_goal(
            rows,
            "rtt tunnel p50 ≤ 3x UDP p50 on the same kind of link (issue 14)",
            ("rtt_funnelrt_tunnel", p50),
            ("rtt_udp", p50),
            |r| r <= 3.0,
        ),
        reported(ratio_goal(
            rows,
            "rtt tunnel p99 / UDP p99 (issue 14: reported)",
            ("rtt_funnelrt_tunnel", p99),
            ("rtt_udp", p99),
            |_| true,
        )),
        ratio_goal(
            rows,
            "rtt spin p50 ≤ 1.25x iceoryx2-only p50",
            (fs, p50),
            ("rtt_iceoryx2_spin", p50),
            |r| r <= 1.25,
        ),
        ratio_goal(
            rows,
            "rtt spin p99.9 ≤ 2x iceoryx2-only p99.9",
            (fs, p999),
            ("rtt_iceoryx2_spin", p999),
            |r| r <= 2.0,
        ),
        ratio_goal(
            rows,
            "rtt spin p50 ≥ 5x below UDS blocking p50",
            ("rtt_uds", p50),
            (fs, p50),
            |r| r >= 5.0,
        ),
        ratio_goal(
            rows,
            "rtt spin p50 ≥ 1.5x below UDS busy-poll p50",
            ("rtt_uds_spin", p50),
            (fs, p50),
            |r| r >= 1.5,
        ),
        reported(ratio_goal(
            rows,
            "rtt spin p50 / atomic floor p50",
            (fs, p50),
            ("rtt_atomic", p50),
            |_| true,
        )),
        ratio_goal(
            rows,
            "rtt blocking p50 ≤ 1.5x UDS blocking p50",
            ("rtt_funnelrt_block", p50),
            ("rtt_uds", p50),
            |r| r <= 1.5,
        ),
        ratio_goal(
            rows,
            "rtt blocking p99 ≤ 1.5x UDS blocking p99",
            ("rtt_funnelrt_block", p99),
            ("rtt_uds", p99),
            |r| r <= 1.5,
        ),
    ];
    for rate in ["1khz", "10khz"] {
        let ct = format!("wake_cyclictest_{rate}");
        for mode in ["sleep", "spin", "hybrid"] {
            let row = format!("wake_{mode}_{rate}");
            g.push(ratio_goal(
                rows,
                &format!("{row} lateness p99 ≤ 1.5x cyclictest p99"),
                (&row, p99),
                (&ct, p99),
                |r| r <= 1.5,
            ));
            if mode != "sleep" {
                g.push(ratio_goal(
                    rows,
                    &format!("{row} lateness p99 below cyclictest p99"),
                    (&row, p99),
                    (&ct, p99),
                    |r| r < 1.0,
                ));
            }
        }
    }
    for mode in ["spin", "hybrid"] {
        let name = format!("wake_{mode}_1khz");
        g.push(match find(rows, &name) {
            Some(r) => {
                let secs = r
                    .extra
                    .get("duration_s")
                    .and_then(|v| v.as_f64())
                    .unwrap_or(0.0);
                let misses = extra_u64(r, "deadline_misses");
                let steal = |r: &Row| {
                    r.extra.get("steal_ms").map_or(String::new(), |s| {
                        format!(" ({s} ms stolen by the hypervisor)")
                    })
                };
                let machine = find(rows, "wake_cyclictest_1khz").map_or(String::new(), |c| {
                    format!(
                        ", cyclictest on the same core: {}{}",
                        extra_u64(c, "deadline_misses"),
                        steal(c)
                    )
                });
                Goal {
                    what: format!("{name}: zero deadline misses over 60 s, quiet machine"),
                    measured: format!(
                        "{misses} misses in {secs:.0} s{}{machine}{}",
                        steal(r),
                        if quick {
                            " (quick run: shorter than the 60 s the goal asks)"
                        } else {
                            ""
                        }
                    ),
                    verdict: if secs < 59.0 {
                        Verdict::NotEvaluable
                    } else {
                        Verdict::of(misses == 0)
                    },
                }
            }
            None => Goal {
                what: format!("{name}: zero misses"),
                measured: format!("{name} missing"),
                verdict: Verdict::NotEvaluable,
            },
        });
    }
    for r in rows
        .iter()
        .filter(|r| r.name.ends_with("_load") && !r.name.contains("cyclictest"))
    {
        let on_grid = r
            .extra
            .get("on_grid_at_end")
            .and_then(|v| v.as_bool())
            .unwrap_or(false);
        g.push(Goal {
            what: format!(
                "{} under load: misses counted, loop not behind at the end",
                r.name
            ),
            measured: format!(
                "{} misses, {} periods skipped, last tenth of the run: p50 {} p99 {}",
                extra_u64(r, "deadline_misses"),
                extra_u64(r, "skipped_periods"),
                fmt_ns(extra_u64(r, "tail_p50_ns")),
                fmt_ns(extra_u64(r, "tail_p99_ns"))
            ),
            verdict: Verdict::of(on_grid),
        });
    }
    g
}

/// Prints the rows and goals to stdout.
pub fn print(rows: &[Row], goals: &[Goal], skipped: &[String]) {
    println!();
    println!(
        "{:<28} {:>10} {:>10} {:>10} {:>10} {:>9}  policy",
        "row", "p50", "p99", "p99.9", "max", "count"
    );
    for r in rows {
        let [p50, p99, p999, max] = r.summary();
        println!(
            "{:<28} {p50:>10} {p99:>10} {p999:>10} {max:>10} {:>9}  {}",
            r.name,
            r.hist.len(),
            r.policy.0
        );
    }
    for s in skipped {
        println!("skipped: {s}");
    }
    println!();
    println!("goals of issue 6 (this run):");
    for g in goals {
        println!("  [{:^7}] {:<58} {}", g.verdict.mark(), g.what, g.measured);
    }
}

/// Writes the JSON list of rows to `path`.
pub fn write_json(path: &Path, rows: &[Row]) -> Result<(), String> {
    let list: Vec<serde_json::Value> = rows.iter().map(Row::to_json).collect();
    let text = serde_json::to_string_pretty(&list).map_err(|e| e.to_string())?;
    std::fs::write(path, text + "\n").map_err(|e| format!("{}: {e}", path.display()))
}

/// Appends the dated row set of this run to `path` (BENCHMARKS.md), creating it with a header.
pub fn append_markdown(
    path: &Path,
    when: &str,
    command: &str,
    machine: &Machine,
    rows: &[Row],
    goals: &[Goal],
    skipped: &[String],
) -> Result<(), String> {
    let mut s = String::new();
    if !path.exists() {
        s.push_str(
            "# Benchmarks\n\nEvery run of `cargo bench --bench latency` appends its rows here \
             (docs/benchmarks.md says what each row means). Times in ns unless marked.\n",
        );
    }
    let _ = writeln!(
        s,
        "\n## {when}: `{command}`\n\nMachine: {}.\n",
        machine.line()
    );
    let _ = writeln!(
        s,
        "| row | p50 | p99 | p99.9 | max | count | policy | notes |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|---|---|");
    for r in rows {
        let parts = r
            .parts
            .iter()
            .map(|(part, h)| format!("{part} p50 {}", fmt_ns(h.value_at_quantile(0.5))));
        let notes: Vec<String> = r
            .extra
            .iter()
            .filter(|(k, _)| k.as_str() != "command")
            .map(|(k, v)| format!("{k}={}", v.to_string().trim_matches('"')))
            .chain(parts)
            .collect();
        let [p50, p99, p999, max] = r.summary();
        let _ = writeln!(
            s,
            "| {} | {p50} | {p99} | {p999} | {max} | {} | {} | {} |",
            r.name,
            r.hist.len(),
            r.policy.0,
            notes.join(", ")
        );
    }
    for sk in skipped {
        let _ = writeln!(s, "\nSkipped: {sk}");
    }
    let _ = writeln!(s, "\n| goal (issue 6) | measured | |\n|---|---|---|");
    for g in goals {
        let _ = writeln!(s, "| {} | {} | {} |", g.what, g.measured, g.verdict.mark());
    }
    use std::io::Write;
    std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .and_then(|mut f| f.write_all(s.as_bytes()))
        .map_err(|e| format!("{}: {e}", path.display()))
}
