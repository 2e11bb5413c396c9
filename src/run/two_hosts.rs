//! The processes of `funnelrt run --two-hosts`: the controller and its bridge on one test host,
//! the plant and its bridge on the other ([`super::hosts`]), the faults a test can inject (the
//! link down for a while, the plant host's bridge killed and restarted), and the link figures
//! the bridges measured, for `timing.json`.
//!
//! A fault starts at a time of the run, not a time after the launch: at the first supervision
//! tick at which the plant time of the newest state the plant host's bridge carried (its
//! progress file, [`funnelrt_bridge::progress`]) has reached the window's start; it lasts the
//! window's duration of wall time from then. Timed from the launch, a fault could fall before
//! the run began or after it ended on a loaded machine (the start alone takes seconds), and a
//! fault test then passed without its fault.

use std::path::{Path, PathBuf};
use std::process::{Child, Command, ExitStatus};

use funnelrt_bridge::Role;
use funnelrt_bridge::report_file;
use funnelrt_shared::realtime;
use funnelrt_shared::time::Nanos;

use super::hosts::{Hosts, Side};

/// The bridges as the launcher names them, in the order of [`Running`]'s slots.
const BRIDGE_NAMES: [&str; 2] = ["the controller host's bridge", "the plant host's bridge"];

/// A fault window: from plant time `at` on, for `for_s` seconds of wall time.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultWindow {
    /// Start: the plant time t (s, the scenario's clock) the run has reached.
    pub at: f64,
    /// Duration (s of wall time from the start).
    pub for_s: f64,
}

/// What `--two-hosts` adds to a run.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct TwoHosts {
    /// Take the veth link down for this window (`ip link set .. down`, then up).
    pub link_down: Option<FaultWindow>,
    /// SIGKILL the plant host's bridge in this window and start a new one after it.
    pub bridge_kill: Option<FaultWindow>,
}

/// A fault's progress.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Phase {
    /// Not begun: the run has not reached the window's start.
    Pending,
    /// Begun at this wall time, the run at this plant time (s).
    Active { since: Nanos, plant_t: f64 },
    /// Over; it began at this plant time (s) and lasted this long (s of wall time).
    Over { plant_t: f64, lasted_s: f64 },
}

impl Phase {
    /// The next phase of a fault of window `w`, the run at plant time `plant_t` (None: no
    /// state carried yet) and the wall clock at `now`.
    fn next(self, w: Option<FaultWindow>, plant_t: Option<f64>, now: Nanos) -> Self {
        let Some(w) = w else { return self };
        match self {
            Phase::Pending => match plant_t {
                Some(t) if t >= w.at => Phase::Active {
                    since: now,
                    plant_t: t,
                },
                _ => self,
            },
            Phase::Active { since, plant_t } => {
                let lasted_s = (now - since).as_secs_f64();
                if lasted_s >= w.for_s {
                    Phase::Over { plant_t, lasted_s }
                } else {
                    self
                }
            }
            Phase::Over { .. } => self,
        }
    }

    /// The same phase, an active one's wall time restarted now: called once its fault is in
    /// place.
    fn started_now(self) -> Self {
        match self {
            Phase::Active { plant_t, .. } => Phase::Active {
                since: realtime::now(),
                plant_t,
            },
            other => other,
        }
    }

    fn is_active(self) -> bool {
        matches!(self, Phase::Active { .. })
    }

    /// What `timing.json` says of the fault: when it began (plant time) and how long it
    /// lasted, null when it never began.
    fn report(self, w: Option<FaultWindow>, end: Nanos) -> serde_json::Value {
        let Some(w) = w else {
            return serde_json::Value::Null;
        };
        let (began, lasted) = match self {
            Phase::Pending => (None, None),
            Phase::Active { since, plant_t } => (Some(plant_t), Some((end - since).as_secs_f64())),
            Phase::Over { plant_t, lasted_s } => (Some(plant_t), Some(lasted_s)),
        };
        serde_json::json!({
            "at_plant_t_s": w.at,
            "for_s": w.for_s,
            "began_at_plant_t_s": began,
            "lasted_s": lasted,
        })
    }
}

/// The running two-host setup: the hosts, both bridges, the fault schedule.
pub struct Running {
    hosts: Hosts,
    bridges: [Option<Child>; 2],
    /// Program and arguments of the plant host's bridge, to restart it.
    plant_bridge: (std::ffi::OsString, Vec<std::ffi::OsString>),
    settings: TwoHosts,
    /// The plant host's bridge's progress file ([`funnelrt_bridge::progress`]).
    progress: PathBuf,
    link: Phase,
    kill: Phase,
    /// Bridges started in all (2, plus one per restart).
    pub bridge_starts: u32,
}

/// The bridge command of `role` for a run on `prefix` writing into `out`.
fn bridge_command(
    base: Command,
    role: Role,
    prefix: &str,
    endpoint: &str,
    out: &Path,
    no_rt: bool,
) -> Command {
    let mut cmd = base;
    cmd.args(["--role", role.name(), "--services", prefix]);
    match role {
        Role::Controller => cmd.args(["--listen", endpoint]),
        Role::Plant => cmd
            .args(["--connect", endpoint, "--progress"])
            .arg(progress_file(out)),
    };
    cmd.arg("--out").arg(out);
    if no_rt {
        cmd.arg("--no-rt");
    }
    cmd
}

/// The plant host's bridge's progress file in the output directory (removed at the end).
pub fn progress_file(out: &Path) -> PathBuf {
    out.join(".bridge-plant.progress")
}

impl Running {
    /// Creates the hosts and starts both bridges; `make` builds a fresh command of this
    /// executable's given subcommand.
    pub fn start(
        settings: TwoHosts,
        prefix: &str,
        out: &Path,
        no_rt: bool,
        make: &dyn Fn(&str) -> anyhow::Result<Command>,
    ) -> anyhow::Result<Self> {
        let mut hosts = Hosts::create()?;
        let endpoint = hosts.endpoint();
        let cmd = |role| -> anyhow::Result<Command> {
            Ok(bridge_command(
                make("bridge")?,
                role,
                prefix,
                &endpoint,
                out,
                no_rt,
            ))
        };
        let plant_cmd = cmd(Role::Plant)?;
        let plant_bridge = (
            plant_cmd.get_program().to_owned(),
            plant_cmd.get_args().map(ToOwned::to_owned).collect(),
        );
        let bridges = [
            Some(hosts.spawn(
                Side::Controller,
                cmd(Role::Controller)?,
                "controller's bridge",
            )?),
            Some(hosts.spawn(Side::Plant, plant_cmd, "plant's bridge")?),
        ];
        eprintln!(
            "funnelrt run --two-hosts: hosts {} and {} joined by a veth pair, zenoh on {endpoint}; \
             the plant host's clock runs {} s ahead",
            Side::Controller.name(),
            Side::Plant.name(),
            super::hosts::PLANT_CLOCK_AHEAD_S
        );
        Ok(Self {
            hosts,
            bridges,
            plant_bridge,
            settings,
            progress: progress_file(out),
            link: Phase::Pending,
            kill: Phase::Pending,
            bridge_starts: 2,
        })
    }

    /// Starts a process on a host.
    pub fn spawn(&mut self, side: Side, cmd: Command, what: &str) -> anyhow::Result<Child> {
        self.hosts.spawn(side, cmd, what)
    }

    /// Advances the fault schedule (called by the launcher's supervision loop), and returns a
    /// bridge that ended outside the schedule (its name and how), once: a dead bridge ends the
    /// run as a dead child does, named at once instead of leaving both sides stale.
    pub fn tick(&mut self) -> anyhow::Result<Option<(&'static str, ExitStatus)>> {
        let now = realtime::now();
        let plant_t = funnelrt_bridge::progress::read(&self.progress).map(Nanos::as_secs_f64);
        let link = self.link.next(self.settings.link_down, plant_t, now);
        if link.is_active() != self.link.is_active() {
            let up = !link.is_active();
            if up {
                eprintln!("funnelrt run --two-hosts: link up");
            } else {
                eprintln!(
                    "funnelrt run --two-hosts: link down at plant time t = {:.3} s",
                    plant_t.unwrap_or(f64::NAN)
                );
            }
            self.hosts.set_link(up)?;
            // The window's wall time runs from when the link is down, not from the tick that
            // decided it: starting `ip` took up to 110 ms under load. Likewise it ends when
            // the link is up again, so that `lasted_s` is the link's real downtime.
            self.link = match (link, self.link) {
                (Phase::Over { plant_t, .. }, Phase::Active { since, .. }) => Phase::Over {
                    plant_t,
                    lasted_s: (realtime::now() - since).as_secs_f64(),
                },
                (l, _) => l.started_now(),
            };
        } else {
            self.link = link;
        }
        let kill = self.kill.next(self.settings.bridge_kill, plant_t, now);
        if kill.is_active() != self.kill.is_active() {
            if kill.is_active() {
                eprintln!(
                    "funnelrt run --two-hosts: killing the plant host's bridge at plant time t = \
                     {:.3} s",
                    plant_t.unwrap_or(f64::NAN)
                );
                if let Some(mut b) = self.bridges[1].take() {
                    let _ = b.kill();
                    let _ = b.wait();
                }
            } else {
                eprintln!("funnelrt run --two-hosts: restarting the plant host's bridge");
                let mut again = Command::new(&self.plant_bridge.0);
                again.args(&self.plant_bridge.1);
                self.bridges[1] = Some(self.hosts.spawn(Side::Plant, again, "plant's bridge")?);
                self.bridge_starts += 1;
            }
            self.kill = kill.started_now();
        } else {
            self.kill = kill;
        }
        self.dead_bridge()
    }

    /// A bridge that ended outside the fault schedule, once (see [`Self::tick`]).
    fn dead_bridge(&mut self) -> anyhow::Result<Option<(&'static str, ExitStatus)>> {
        // A bridge the schedule did not end (the scheduled kill takes the plant's out first).
        for (slot, name) in self.bridges.iter_mut().zip(BRIDGE_NAMES) {
            if let Some(status) = slot.as_mut().map(Child::try_wait).transpose()?.flatten() {
                *slot = None;
                return Ok(Some((name, status)));
            }
        }
        Ok(None)
    }

    /// Ends both bridges (SIGTERM, then SIGKILL after 5 s) so that they write their reports,
    /// and returns the link figures for `timing.json`; the hosts are removed when `self` drops.
    pub fn finish(mut self, out: &Path) -> serde_json::Value {
        let end = realtime::now();
        if self.link.is_active() {
            let _ = self.hosts.set_link(true);
        }
        for (phase, window, what) in [
            (self.link, self.settings.link_down, "--link-down"),
            (self.kill, self.settings.bridge_kill, "--kill-bridge"),
        ] {
            if let (Phase::Pending, Some(w)) = (phase, window) {
                eprintln!(
                    "funnelrt run --two-hosts: the {what} fault never began: the run did not \
                     reach plant time t = {} s",
                    w.at
                );
            }
        }
        let _ = std::fs::remove_file(&self.progress);
        for b in self.bridges.iter().flatten() {
            // SAFETY: plain syscall on a child we started.
            unsafe { libc::kill(b.id() as libc::pid_t, libc::SIGTERM) };
        }
        let until = realtime::now() + Nanos::from_secs_f64(5.0);
        for b in self.bridges.iter_mut().flatten() {
            while matches!(b.try_wait(), Ok(None)) && realtime::now() < until {
                std::thread::sleep(std::time::Duration::from_millis(10));
            }
            let _ = b.kill();
            let _ = b.wait();
        }
        let read = |role: Role| -> serde_json::Value {
            std::fs::read_to_string(out.join(report_file(role)))
                .ok()
                .and_then(|t| serde_json::from_str(&t).ok())
                .unwrap_or(serde_json::Value::Null)
        };
        let plant = read(Role::Plant);
        let controller = read(Role::Controller);
        let clock = &plant["clock"];
        let true_offset = self.hosts.true_offset_ns();
        let estimate = clock["offset_ns"].as_i64();
        serde_json::json!({
            "link": "veth pair between two network namespaces, zenoh tcp",
            "round_trip_p50_us": clock["round_trip_p50_us"],
            "round_trip_p99_us": clock["round_trip_p99_us"],
            "round_trip_max_us": clock["round_trip_max_us"],
            "clock_outages": clock["outages"],
            "clock_longest_silence_ms": clock["longest_silence_ms"],
            "clock_exchanges_held_by_outage": clock["held_by_outage"],
            "clock_exchanges": clock["exchanges"],
            "offset_estimate_ns": estimate,
            "offset_bound_us": clock["offset_bound_us"],
            "offset_true_ns": true_offset,
            "offset_error_ns": estimate.map(|e| e - true_offset),
            "bridge_starts": self.bridge_starts,
            "faults": {
                "link_down": self.link.report(self.settings.link_down, end),
                "bridge_kill": self.kill.report(self.settings.bridge_kill, end),
            },
            "bridge_plant": plant,
            "bridge_controller": controller,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_fault_begins_at_the_runs_plant_time_and_lasts_its_wall_time() {
        let w = Some(FaultWindow {
            at: 1.5,
            for_s: 0.3,
        });
        let wall = |s: f64| Nanos::from_secs_f64(s);
        // However late the run starts (here 40 s after the launch), nothing before t = 1.5 s.
        let p = Phase::Pending.next(w, None, wall(40.0));
        assert_eq!(p, Phase::Pending);
        let p = p.next(w, Some(1.49), wall(41.49));
        assert_eq!(p, Phase::Pending);
        let p = p.next(w, Some(1.51), wall(41.51));
        assert!(p.is_active());
        let p = p.next(w, Some(1.52), wall(41.80));
        assert!(p.is_active(), "0.29 s of the 0.3 s");
        let p = p.next(w, Some(1.52), wall(41.82));
        assert_eq!(
            p.report(w, wall(50.0))["began_at_plant_t_s"].as_f64(),
            Some(1.51)
        );
        assert!(!p.is_active());
        assert_eq!(p.next(w, Some(2.0), wall(43.0)), p, "once");
        assert!(Phase::Pending.report(w, wall(1.0))["began_at_plant_t_s"].is_null());
    }
}
