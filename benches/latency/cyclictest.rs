//! `wake_cyclictest_*` rows: rt-tests' cyclictest on the same core, for the same duration and
//! period as our loop rows: the reference every real-time Linux user knows. Installed from the
//! distribution's `rt-tests` package when absent (root and apt-get needed); otherwise the row is
//! skipped with the reason.

use std::process::Command;

use crate::stats::{self, Policy, Row};

/// The SCHED_FIFO priority cyclictest runs at (`-p`).
pub const PRIO: i32 = 80;
/// Histogram range of cyclictest (`-h`, µs); later samples count as overflows.
const HIST_US: u64 = 10_000;

/// Finds cyclictest, installing rt-tests once if it is absent; the error says why it cannot.
pub fn ensure() -> Result<String, String> {
    if let Some(p) = which("cyclictest") {
        return Ok(p);
    }
    // SAFETY: a plain query.
    if unsafe { libc::geteuid() } != 0 {
        return Err("cyclictest not found and not root: install the rt-tests package".into());
    }
    if which("apt-get").is_none() {
        return Err("cyclictest not found and no apt-get to install rt-tests".into());
    }
    println!("cyclictest not found: installing rt-tests with apt-get (bounded to 180 s)");
    let ok = Command::new("timeout")
        .args(["180", "apt-get", "install", "-y", "-qq", "rt-tests"])
        .env("DEBIAN_FRONTEND", "noninteractive")
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    which("cyclictest").ok_or_else(|| {
        format!(
            "cyclictest not found; `apt-get install rt-tests` {}",
            if ok { "did not provide it" } else { "failed" }
        )
    })
}

fn which(name: &str) -> Option<String> {
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
        .map(|p| p.to_string_lossy().into_owned())
}

/// Runs cyclictest on `core` with period `period_us` for `secs` seconds and returns row `name`.
pub fn run(bin: &str, name: &str, core: usize, period_us: u64, secs: u64) -> Result<Row, String> {
    let args = [
        "-m".to_string(),
        "-p".into(),
        PRIO.to_string(),
        "-i".into(),
        period_us.to_string(),
        "-a".into(),
        core.to_string(),
        "-t".into(),
        "1".into(),
        "-D".into(),
        secs.to_string(),
        "-q".into(),
        "-h".into(),
        HIST_US.to_string(),
    ];
    let out = Command::new("timeout")
        .arg((secs + 30).to_string())
        .arg(bin)
        .args(&args)
        .output()
        .map_err(|e| format!("cannot run {bin}: {e}"))?;
    if !out.status.success() {
        return Err(format!(
            "cyclictest {} exited with {}: {}",
            args.join(" "),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        ));
    }
    let text = String::from_utf8_lossy(&out.stdout);
    let (hist, overflows) =
        parse(&text).map_err(|e| format!("cannot read cyclictest's output: {e}"))?;
    // Misses as the loop rows count them: a wake a full period late or more.
    let misses = hist.count_between(period_us * 1000, u64::MAX);
    Ok(Row::new(
        name,
        hist,
        Policy(format!("SCHED_FIFO/{PRIO} (cyclictest -p {PRIO})")),
    )
    .with("period_ns", period_us as i64 * 1000)
    .with("resolution_ns", 1000)
    .with("overflows", overflows)
    .with("deadline_misses", misses)
    .with("command", format!("cyclictest {}", args.join(" "))))
}

/// Reads cyclictest's `-q -h` output: bucket lines `µs count`, then `# Max Latencies` and
/// `# Histogram Overflows`; overflowed samples are recorded at the maximum.
pub fn parse(text: &str) -> Result<(hdrhistogram::Histogram<u64>, u64), String> {
    let mut h = stats::histogram();
    let field = |key: &str| -> Option<u64> {
        text.lines()
            .find_map(|l| l.strip_prefix(key))
            .and_then(|v| v.split_whitespace().next()?.parse().ok())
    };
    for line in text.lines().filter(|l| !l.starts_with('#')) {
        let mut it = line.split_whitespace();
        let (Some(us), Some(n)) = (it.next(), it.next()) else {
            continue;
        };
        let (Ok(us), Ok(n)) = (us.parse::<u64>(), n.parse::<u64>()) else {
            continue;
        };
        if n > 0 {
            h.saturating_record_n(us * 1000, n);
        }
    }
    let max = field("# Max Latencies:").ok_or("no `# Max Latencies` line")?;
    let overflows = field("# Histogram Overflows:").ok_or("no `# Histogram Overflows` line")?;
    if overflows > 0 {
        h.saturating_record_n(max * 1000, overflows);
    }
    if h.is_empty() {
        return Err("empty histogram".into());
    }
    Ok((h, overflows))
}
