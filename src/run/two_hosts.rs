//! The processes of `funnelrt run --two-hosts`: the controller and its bridge on one test host,
//! the plant and its bridge on the other ([`super::hosts`]), the faults a test can inject (the
//! link down for a while, the plant host's bridge killed and restarted), and the link figures
//! the bridges measured, for `timing.json`.

use std::path::Path;
use std::process::{Child, Command, ExitStatus};

use funnelrt_bridge::Role;
use funnelrt_bridge::report_file;
use funnelrt_shared::realtime;
use funnelrt_shared::time::Nanos;

use super::hosts::{Hosts, Side};

/// The bridges as the launcher names them, in the order of [`Running`]'s slots.
const BRIDGE_NAMES: [&str; 2] = ["the controller host's bridge", "the plant host's bridge"];

/// A fault window: from `at` seconds after the processes started, for `for_s` seconds.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FaultWindow {
    /// Start, seconds after the launch of the processes.
    pub at: f64,
    /// Duration (s).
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
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Pending,
    Active,
    Over,
}

/// The running two-host setup: the hosts, both bridges, the fault schedule.
pub struct Running {
    hosts: Hosts,
    bridges: [Option<Child>; 2],
    /// Program and arguments of the plant host's bridge, to restart it.
    plant_bridge: (std::ffi::OsString, Vec<std::ffi::OsString>),
    settings: TwoHosts,
    started: Nanos,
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
        Role::Plant => cmd.args(["--connect", endpoint]),
    };
    cmd.arg("--out").arg(out);
    if no_rt {
        cmd.arg("--no-rt");
    }
    cmd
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
            started: realtime::now(),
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
        let elapsed = (realtime::now() - self.started).as_secs_f64();
        let next = |phase: Phase, w: Option<FaultWindow>| match (phase, w) {
            (Phase::Pending, Some(w)) if elapsed >= w.at => Phase::Active,
            (Phase::Active, Some(w)) if elapsed >= w.at + w.for_s => Phase::Over,
            (p, _) => p,
        };
        let link = next(self.link, self.settings.link_down);
        if link != self.link {
            self.link = link;
            let up = link == Phase::Over;
            eprintln!(
                "funnelrt run --two-hosts: link {}",
                if up { "up" } else { "down" }
            );
            self.hosts.set_link(up)?;
        }
        let kill = next(self.kill, self.settings.bridge_kill);
        if kill != self.kill {
            self.kill = kill;
            if kill == Phase::Active {
                eprintln!("funnelrt run --two-hosts: killing the plant host's bridge");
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
        }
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
        if self.link == Phase::Active {
            let _ = self.hosts.set_link(true);
        }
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
            "clock_exchanges": clock["exchanges"],
            "offset_estimate_ns": estimate,
            "offset_bound_us": clock["offset_bound_us"],
            "offset_true_ns": true_offset,
            "offset_error_ns": estimate.map(|e| e - true_offset),
            "bridge_starts": self.bridge_starts,
            "faults": {
                "link_down": self.settings.link_down.map(|w| [w.at, w.for_s]),
                "bridge_kill": self.settings.bridge_kill.map(|w| [w.at, w.for_s]),
            },
            "bridge_plant": plant,
            "bridge_controller": controller,
        })
    }
}
