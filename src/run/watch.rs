//! The launcher's watch over its two children: when one dies before the other, it is said at
//! once with the cause and the run's time and cycle ("plant killed by SIGKILL at t = 1.74 s
//! (cycle 1745)"), and the survivor is ended after a grace of a few periods (the controller
//! needs its stale timeout to go safe and record it) unless the user waits for a restart.
//!
//! The time and cycle come from the controller's telemetry, read as a monitor reads it (a
//! latest-value subscriber on the existing channel, opened once the controller created it);
//! with `--two-hosts`, whose processes run in iceoryx2 instances of their own, the plant time
//! comes from the plant host's bridge's progress file.

use std::os::unix::process::ExitStatusExt as _;
use std::path::PathBuf;
use std::process::ExitStatus;

use funnelrt_shared::msg::{ControllerTelemetry, NO_SEQ};
use funnelrt_shared::services::{self, IpcNode, Latest};

/// Periods the survivor gets after a death before the launcher ends it: the controller's
/// default stale timeout (3) and open-loop grace (`--stale-grace-periods`, 10) plus 5, so its
/// safe episode is in its recording.
pub const GRACE_PERIODS: i64 = 18;

/// What the launcher knows of the run's progress.
pub struct Watch {
    prefix: String,
    /// The launcher's node, created once (creating one scans every node of the machine's
    /// iceoryx2 instance: 0.5–2.7 s per creation under load, measured with strace, which made
    /// each supervision tick that long while the channel did not exist yet).
    node: Option<IpcNode>,
    rx: Option<Latest<ControllerTelemetry>>,
    last: Option<ControllerTelemetry>,
    /// With `--two-hosts` the telemetry is in the controller host's iceoryx2 instance, which
    /// the launcher does not share: the plant host's bridge's progress file instead.
    progress: Option<PathBuf>,
    last_plant_t: Option<f64>,
}

impl Watch {
    /// A watch over the run on `prefix`; nothing is opened yet.
    pub fn new(prefix: &str) -> Self {
        Self {
            prefix: prefix.to_owned(),
            node: None,
            rx: None,
            last: None,
            progress: None,
            last_plant_t: None,
        }
    }

    /// A watch that reads the run's plant time from a bridge's progress file
    /// (`funnelrt_bridge::progress`) instead of the telemetry.
    pub fn of_progress(path: PathBuf) -> Self {
        Self {
            progress: Some(path),
            ..Self::new("")
        }
    }

    /// Takes the newest telemetry sample that answers a state (opening the channel once it
    /// exists): a stale cycle's telemetry (no state, time 0) would date a death at t = 0.
    pub fn poll(&mut self) {
        if let Some(path) = &self.progress {
            if let Some(t) = funnelrt_bridge::progress::read(path) {
                self.last_plant_t = Some(t.as_secs_f64());
            }
            return;
        }
        if self.node.is_none() {
            self.node = services::create_node("funnelrt_launcher").ok();
        }
        if self.rx.is_none()
            && let Some(node) = &self.node
        {
            self.rx = Latest::<ControllerTelemetry>::open_existing(node, &self.prefix).ok();
        }
        if let Some(rx) = &self.rx
            && let Ok(Some(sample)) = rx.newest()
            && sample.state_seq != NO_SEQ
        {
            self.last = Some(sample);
        }
    }

    /// "`role` killed by SIGKILL at t = 1.74 s (cycle 1745)", from the newest telemetry (with
    /// a progress file: "at plant time t = 1.74 s").
    pub fn death(&self, role: &str, status: ExitStatus) -> String {
        let when = match (self.last, self.last_plant_t) {
            (Some(s), _) => format!(" at t = {:.2} s (cycle {})", s.t.as_secs_f64(), s.seq),
            (None, Some(t)) => format!(" at plant time t = {t:.2} s"),
            (None, None) => " before the controller's first cycle".into(),
        };
        format!("{role} {}{when}", exit_cause(status))
    }
}

/// How a process ended, in words: "killed by SIGKILL", "exited with code 1".
pub fn exit_cause(status: ExitStatus) -> String {
    if let Some(signal) = status.signal() {
        let name = match signal {
            libc::SIGKILL => "SIGKILL".into(),
            libc::SIGTERM => "SIGTERM".into(),
            libc::SIGINT => "SIGINT".into(),
            libc::SIGSEGV => "SIGSEGV".into(),
            libc::SIGABRT => "SIGABRT".into(),
            libc::SIGBUS => "SIGBUS".into(),
            libc::SIGFPE => "SIGFPE".into(),
            libc::SIGILL => "SIGILL".into(),
            other => format!("signal {other}"),
        };
        format!("killed by {name}")
    } else {
        match status.code() {
            Some(0) => "exited normally".into(),
            Some(code) => format!("exited with code {code}"),
            None => "ended".into(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn causes_name_the_signal_or_the_exit_code() {
        assert_eq!(
            exit_cause(ExitStatus::from_raw(libc::SIGKILL)),
            "killed by SIGKILL"
        );
        assert_eq!(
            exit_cause(ExitStatus::from_raw(1 << 8)),
            "exited with code 1"
        );
        assert_eq!(exit_cause(ExitStatus::from_raw(0)), "exited normally");
    }
}
