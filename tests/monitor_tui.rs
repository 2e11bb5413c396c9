//! `funnelrt monitor`'s terminal screen in a real terminal (tmux, read with capture-pane):
//! started before the run it says it is waiting, shows the run's |e| and figures while it runs,
//! and the run's own figures from its summary.json when it ended; `q` ends it.

mod common;

use std::process::Command;
use std::time::{Duration, Instant};

/// tmux is on the machine (CI installs it: .ci/run).
fn tmux_available() -> Result<(), String> {
    match Command::new("tmux").arg("-V").output() {
        Ok(out) if out.status.success() => Ok(()),
        _ => Err("tmux cannot be started (install it: apt-get install tmux)".into()),
    }
}

/// A tmux session of this test, killed when dropped (also when the test fails).
struct Session(String);

impl Session {
    fn start(name: &str, command: &str) -> Self {
        let ok = Command::new("tmux")
            .args([
                "new-session",
                "-d",
                "-s",
                name,
                "-x",
                "120",
                "-y",
                "40",
                command,
            ])
            .status()
            .expect("tmux runs")
            .success();
        assert!(ok, "tmux new-session failed");
        Session(name.to_owned())
    }

    /// The visible screen of the session's pane, or `None` once the session has ended.
    fn screen(&self) -> Option<String> {
        let out = Command::new("tmux")
            .args(["capture-pane", "-p", "-t", &self.0])
            .output()
            .expect("tmux runs");
        out.status.success().then(|| common::text(&out.stdout))
    }

    /// Waits until the screen contains every one of `words`, and returns it; fails after
    /// `limit` with the last screen.
    fn wait_for(&self, words: &[&str], limit: Duration) -> String {
        let start = Instant::now();
        let mut last = String::new();
        while start.elapsed() < limit {
            match self.screen() {
                Some(s) if words.iter().all(|w| s.contains(w)) => return s,
                Some(s) => last = s,
                None => panic!("the session ended; last screen:\n{last}"),
            }
            std::thread::sleep(Duration::from_millis(100));
        }
        panic!("the screen never showed {words:?} within {limit:?}; last screen:\n{last}");
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        let _ = Command::new("tmux")
            .args(["kill-session", "-t", &self.0])
            .status();
    }
}

#[test]
fn the_monitor_screen_waits_for_the_run_follows_it_and_shows_its_summary() {
    if !common::require(
        "the_monitor_screen_waits_for_the_run_follows_it_and_shows_its_summary",
        tmux_available(),
    ) {
        return;
    }
    let dir = common::out_dir("monitor_tui");
    let scenario = common::with_horizon("b-mismatch.toml", 3.0, &dir);
    let out = dir.join("run");
    let prefix = common::unique_prefix("monitor_tui");
    let name = format!("funnelrt-monitor-tui-{}", std::process::id());
    let session = Session::start(
        &name,
        &format!(
            "{} monitor --services {prefix} --once",
            common::funnelrt_bin()
        ),
    );
    session.wait_for(&["waiting for a funnelrt run"], Duration::from_secs(20));

    let mut run = common::start_launcher(common::funnelrt_bin(), &scenario, &out, &prefix, &[]);
    let live = session.wait_for(
        &["attached", "min margin", "cycle"],
        Duration::from_secs(120),
    );
    assert!(live.contains(&prefix), "{live}");
    // The screen says what the minimum covers.
    assert!(
        live.contains("(since attach") || live.contains("(every cycle so far)"),
        "{live}"
    );
    assert!(
        common::wait_bounded(&mut run, Duration::from_secs(120)),
        "the run failed"
    );
    let ended = session.wait_for(
        &["run ended", "whole run (summary.json)"],
        Duration::from_secs(30),
    );
    let summary = common::json(&out.join("summary.json"));
    let min_margin = format!("min margin {:.4}", summary["min_margin"].as_f64().unwrap());
    assert!(ended.contains(&min_margin), "{min_margin}:\n{ended}");

    // --once: the last picture stays until q.
    let _ = Command::new("tmux")
        .args(["send-keys", "-t", &name, "q"])
        .status();
    let start = Instant::now();
    while session.screen().is_some() {
        assert!(
            start.elapsed() < Duration::from_secs(30),
            "the monitor did not end on q"
        );
        std::thread::sleep(Duration::from_millis(100));
    }
}
