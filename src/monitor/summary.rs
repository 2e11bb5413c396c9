//! The run's own figures for the monitor's end screen: where the run writes its recording
//! (the controller's `--out`, read from its command line while it runs) and the figures of the
//! `summary.json` the launcher writes there when the run ends. The monitor's own figures cover
//! only the samples it saw; these cover the whole run.

use std::path::{Path, PathBuf};
use std::time::{Duration, Instant, SystemTime};

/// How long after the last telemetry sample the monitor waits for `summary.json` (the launcher
/// writes it after both processes ended and the recording is assembled).
pub const SUMMARY_WAIT: Duration = Duration::from_secs(10);

/// The output directory of the run on `prefix`, looked up among the running runs (`None` while
/// none of its processes tells it, e.g. before the controller opened its ports).
pub fn out_dir_of_run(prefix: &str) -> Option<PathBuf> {
    funnelrt_shared::services::running_runs()
        .ok()?
        .into_iter()
        .find(|r| r.prefix == prefix)
        .and_then(|r| out_dir_of(&r.pids))
}

/// The figures of a run's `summary.json` that the monitor shows when the run ends.
#[derive(Clone, Debug, PartialEq)]
pub struct RunFigures {
    /// The file they were read from.
    pub path: PathBuf,
    /// min_t (1 − ‖e‖/radius) over the whole run (NaN when the summary has none).
    pub min_margin: f64,
    /// max_t ‖e‖ (m).
    pub max_e: f64,
    /// max_t ‖u‖.
    pub max_u: f64,
    /// The first time (s) the true error was on or outside the funnel; `None`: it held.
    pub first_exit: Option<f64>,
    /// The run reached the end of its horizon.
    pub completed: bool,
    /// Deadline misses of the whole run.
    pub deadline_misses: u64,
}

/// The output directory of the run whose telemetry service the processes `pids` have live
/// nodes on: the `--out` argument of the one that is a `controller` process (or the launcher,
/// when given one), relative to its working directory (`/proc/PID/cmdline` and `/proc/PID/cwd`). `None` when none is readable
/// (another user's processes, another pid namespace, a controller of another kind).
pub fn out_dir_of(pids: &[i32]) -> Option<PathBuf> {
    pids.iter().find_map(|pid| {
        let cmdline = std::fs::read(format!("/proc/{pid}/cmdline")).ok()?;
        let args: Vec<String> = cmdline
            .split(|&b| b == 0)
            .map(|a| String::from_utf8_lossy(a).into_owned())
            .collect();
        out_arg_of_controller(&args).map(|out| {
            let out = PathBuf::from(out);
            if out.is_absolute() {
                out
            } else {
                std::fs::read_link(format!("/proc/{pid}/cwd"))
                    .map_or(out.clone(), |cwd| cwd.join(&out))
            }
        })
    })
}

/// The value of `--out` in the command line `args` of a controller process (`funnelrt
/// controller … --out DIR` or `funnelrt-controller … --out DIR`) or of the launcher given one
/// (`funnelrt run … --out DIR`: the directory where it writes `summary.json`).
fn out_arg_of_controller(args: &[String]) -> Option<&str> {
    let program = Path::new(args.first()?).file_name()?.to_str()?;
    let is_controller = program == "funnelrt-controller"
        || args.get(1).is_some_and(|a| a == "controller" || a == "run");
    if !is_controller {
        return None;
    }
    let at = args.iter().position(|a| a == "--out")?;
    args.get(at + 1).map(String::as_str)
}

/// Waits up to `wait` for `out/summary.json` written after `since`, and reads its figures.
/// `None` when it does not appear in time or cannot be read.
pub fn wait_for_figures(out: &Path, since: SystemTime, wait: Duration) -> Option<RunFigures> {
    let path = out.join("summary.json");
    let until = Instant::now() + wait;
    loop {
        let fresh = std::fs::metadata(&path)
            .and_then(|m| m.modified())
            .is_ok_and(|t| t >= since);
        if fresh && let Some(figures) = read_figures(&path) {
            return Some(figures);
        }
        if Instant::now() >= until {
            return None;
        }
        std::thread::sleep(Duration::from_millis(100));
    }
}

/// The figures of the summary file at `path` (`None` when it is missing or not a summary,
/// e.g. still being written).
fn read_figures(path: &Path) -> Option<RunFigures> {
    let text = std::fs::read_to_string(path).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    let num = |k: &str| {
        v.get(k)
            .and_then(serde_json::Value::as_f64)
            .unwrap_or(f64::NAN)
    };
    Some(RunFigures {
        path: path.to_owned(),
        min_margin: num("min_margin"),
        max_e: num("max_e"),
        max_u: num("max_u"),
        first_exit: v.get("first_exit")?.as_f64(),
        completed: v.get("completed")?.as_bool()?,
        deadline_misses: v.get("deadline_misses")?.as_u64()?,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(a: &[&str]) -> Vec<String> {
        a.iter().map(|s| (*s).to_owned()).collect()
    }

    #[test]
    fn the_out_dir_is_the_controllers_out_argument() {
        let ctrl = args(&["/x/funnelrt", "controller", "s.toml", "--out", "out/a"]);
        assert_eq!(out_arg_of_controller(&ctrl), Some("out/a"));
        let alone = args(&["funnelrt-controller", "s.toml", "--out", "/abs"]);
        assert_eq!(out_arg_of_controller(&alone), Some("/abs"));
        // The plant has an --out too, but it is not where the summary goes.
        let plant = args(&["/x/funnelrt", "plant", "s.toml", "--out", "out/a"]);
        assert_eq!(out_arg_of_controller(&plant), None);
        let launcher = args(&["funnelrt", "run", "s.toml", "--out", "out/a"]);
        assert_eq!(out_arg_of_controller(&launcher), Some("out/a"));
        let monitor = args(&["funnelrt", "monitor", "--csv", "x.csv"]);
        assert_eq!(out_arg_of_controller(&monitor), None);
    }

    #[test]
    fn a_summary_older_than_the_attach_is_not_taken() {
        let dir = std::env::temp_dir().join(format!("monitor_summary_{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("summary.json");
        std::fs::write(
            &path,
            r#"{"min_margin":0.41,"max_e":0.002,"max_u":1.5,"first_exit":null,
               "completed":true,"deadline_misses":3}"#,
        )
        .unwrap();
        let later = SystemTime::now() + Duration::from_secs(3600);
        assert_eq!(wait_for_figures(&dir, later, Duration::ZERO), None);
        let f = wait_for_figures(&dir, SystemTime::UNIX_EPOCH, Duration::ZERO).unwrap();
        assert_eq!(
            (f.min_margin, f.deadline_misses, f.first_exit),
            (0.41, 3, None)
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
