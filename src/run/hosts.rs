//! `funnelrt run --two-hosts`: two test hosts on one machine, each a network namespace with a
//! private mount namespace (its own `/dev/shm` and iceoryx2 root, so the two iceoryx2 instances
//! share nothing) joined by a veth pair, the plant's host also in a time namespace whose
//! `CLOCK_MONOTONIC` runs [`PLANT_CLOCK_AHEAD_S`] ahead, so that no code can lean on a shared
//! clock unnoticed. Needs root. Everything is removed when [`Hosts`] is dropped: at the end, on
//! failure, and after Ctrl-C (the launcher's loops see the signal and return); a launcher killed
//! outright leaves the removal to a reaper process that outlives it ([`Reaper`]).

use std::fs::File;
use std::os::fd::{AsRawFd as _, RawFd};
use std::os::unix::process::CommandExt as _;
use std::process::{Child, Command};

/// How far the plant host's `CLOCK_MONOTONIC` runs ahead of the controller host's (s).
pub const PLANT_CLOCK_AHEAD_S: i64 = 1000;

/// The zenoh port the controller host's bridge listens on.
pub const ZENOH_PORT: u16 = 7447;

/// Which of the two hosts.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Side {
    /// Runs the controller and the bridge that listens.
    Controller,
    /// Runs the plant and the bridge that connects.
    Plant,
}

/// One test host: its network namespace (a name under /run/netns), its interface and address,
/// and, once its first process runs, handles on its mount (and time) namespace that later
/// processes join.
struct Host {
    netns: String,
    link: String,
    addr: &'static str,
    clock_ahead_s: i64,
    joined: Option<(File, File)>,
}

/// The two hosts of a run; dropping it removes both namespaces (and with them the veth pair).
pub struct Hosts {
    controller: Host,
    plant: Host,
    /// The reaper that removes both hosts if the launcher dies without dropping this
    /// ([`Reaper`]).
    reaper: Option<Reaper>,
}

/// How long the reaper lets the processes left in the hosts end on their own (the SIGTERM of
/// their parent-death signal) before it SIGKILLs them and removes the namespaces (s).
const REAPER_GRACE_S: f64 = 0.4;

/// What the reaper runs (`sh -c`, the two namespace names as `$1` and `$2`, the grace in ns as
/// `$3`): it blocks on its stdin, a pipe whose only writer is the launcher, so the read returns
/// at the launcher's end however it ends (SIGKILL included; Ctrl-C and hang-up are ignored, the
/// launcher handles those); then it waits up to the grace for the processes left in either
/// namespace, SIGKILLs those still there, and removes both namespaces. After a normal end [`Hosts`] has removed
/// them already and the script finds nothing.
const REAPER_SCRIPT: &str = r#"trap '' INT HUP
read -r _
end=$(( $(date +%s%N) + $3 ))
while :; do
  pids=$(ip netns pids "$1" 2>/dev/null; ip netns pids "$2" 2>/dev/null)
  [ -z "$pids" ] && break
  [ "$(date +%s%N)" -ge "$end" ] && break
  sleep 0.02
done
[ -n "$pids" ] && kill -9 $pids 2>/dev/null
ip netns del "$1" 2>/dev/null
ip netns del "$2" 2>/dev/null
exit 0"#;

/// A process that outlives a killed launcher and removes its hosts: the network namespaces
/// are bind mounts under /run/netns that no process death removes, and the parent-death signal
/// of the processes in them ends those but not the mounts. Started before the namespaces are
/// created, without the parent-death signal, holding the read end of a pipe the launcher writes
/// to ([`REAPER_SCRIPT`]).
struct Reaper {
    child: Child,
    /// The launcher's end of the pipe: dropping it (or the launcher's death) starts the reaper.
    pipe: Option<std::process::ChildStdin>,
}

impl Reaper {
    fn start(controller: &str, plant: &str) -> anyhow::Result<Self> {
        let grace_ns = (REAPER_GRACE_S * 1e9).round() as u64;
        let mut child = Command::new("sh")
            .args(["-c", REAPER_SCRIPT, "funnelrt-reaper", controller, plant])
            .arg(grace_ns.to_string())
            .stdin(std::process::Stdio::piped())
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .map_err(|e| {
                anyhow::anyhow!("--two-hosts: cannot start the hosts' reaper (sh): {e}")
            })?;
        let pipe = child.stdin.take();
        Ok(Self { child, pipe })
    }

    /// Lets the reaper run (its hosts removed already) and waits for it, at most 2 s.
    fn finish(&mut self) {
        drop(self.pipe.take());
        let until = std::time::Instant::now() + std::time::Duration::from_secs(2);
        while matches!(self.child.try_wait(), Ok(None)) && std::time::Instant::now() < until {
            std::thread::sleep(std::time::Duration::from_millis(5));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

fn ip(args: &[&str]) -> anyhow::Result<()> {
    let out = Command::new("ip")
        .args(args)
        .output()
        .map_err(|e| anyhow::anyhow!("--two-hosts: cannot run `ip` (iproute2): {e}"))?;
    if !out.status.success() {
        anyhow::bail!(
            "--two-hosts: `ip {}` failed: {}",
            args.join(" "),
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    Ok(())
}

/// Removes the namespaces of earlier runs whose launcher died without cleaning up (named
/// `frt<pid>c`/`frt<pid>p` after a pid that no longer exists).
fn remove_stale() {
    let Ok(dir) = std::fs::read_dir("/run/netns") else {
        return;
    };
    for entry in dir.flatten() {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix("frt")
            .and_then(|r| r.strip_suffix(['c', 'p']))
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if !std::path::Path::new(&format!("/proc/{pid}")).exists() {
            let removed = ip(&["netns", "del", &name]).is_ok();
            eprintln!(
                "funnelrt run --two-hosts: {} the stale network namespace {name} of a launcher \
                 (pid {pid}) that is gone",
                if removed {
                    "removed"
                } else {
                    "could not remove"
                }
            );
        }
    }
}

impl Hosts {
    /// Creates both hosts and the link between them; an error that says so without root.
    pub fn create() -> anyhow::Result<Self> {
        // SAFETY: plain syscall.
        if unsafe { libc::geteuid() } != 0 {
            anyhow::bail!(
                "--two-hosts needs root (it creates network namespaces, a veth pair and mounts); \
                 run it as root, or run `funnelrt controller --zenoh-listen ..` and `funnelrt \
                 plant --zenoh-connect ..` on two machines (docs/deployment.md)"
            );
        }
        remove_stale();
        let pid = std::process::id();
        let (controller, plant) = (format!("frt{pid}c"), format!("frt{pid}p"));
        let reaper = Some(Reaper::start(&controller, &plant)?);
        let hosts = Self {
            controller: Host {
                netns: controller.clone(),
                link: controller,
                addr: "10.213.0.1",
                clock_ahead_s: 0,
                joined: None,
            },
            plant: Host {
                netns: plant.clone(),
                link: plant,
                addr: "10.213.0.2",
                clock_ahead_s: PLANT_CLOCK_AHEAD_S,
                joined: None,
            },
            reaper,
        };
        // From here on, Drop removes whatever was created.
        let (c, p) = (&hosts.controller, &hosts.plant);
        ip(&["netns", "add", &c.netns])?;
        ip(&["netns", "add", &p.netns])?;
        ip(&[
            "link", "add", &c.link, "netns", &c.netns, "type", "veth", "peer", "name", &p.link,
            "netns", &p.netns,
        ])?;
        for h in [c, p] {
            ip(&[
                "-n",
                &h.netns,
                "addr",
                "add",
                &format!("{}/30", h.addr),
                "dev",
                &h.link,
            ])?;
            ip(&["-n", &h.netns, "link", "set", &h.link, "up"])?;
            ip(&["-n", &h.netns, "link", "set", "lo", "up"])?;
        }
        Ok(hosts)
    }

    fn host(&mut self, side: Side) -> &mut Host {
        match side {
            Side::Controller => &mut self.controller,
            Side::Plant => &mut self.plant,
        }
    }

    /// The controller host's address on the link.
    pub fn controller_addr(&self) -> &'static str {
        self.controller.addr
    }

    /// The zenoh endpoint the controller host's bridge listens on.
    pub fn endpoint(&self) -> String {
        format!("tcp/{}:{ZENOH_PORT}", self.controller.addr)
    }

    /// Takes the link down (`up` false) or up again, from the controller's side.
    pub fn set_link(&self, up: bool) -> anyhow::Result<()> {
        let c = &self.controller;
        ip(&[
            "-n",
            &c.netns,
            "link",
            "set",
            &c.link,
            if up { "up" } else { "down" },
        ])
    }

    /// The true offset of the plant host's clock against the controller host's (ns):
    /// controller − plant, what the plant's bridge estimates.
    pub fn true_offset_ns(&self) -> i64 {
        (self.controller.clock_ahead_s - self.plant.clock_ahead_s) * 1_000_000_000
    }

    /// Starts `cmd` on `side`'s host: in its network namespace and in its private mount (and
    /// time) namespace, created by the host's first process and joined by the later ones.
    pub fn spawn(&mut self, side: Side, mut cmd: Command, what: &str) -> anyhow::Result<Child> {
        let host = self.host(side);
        let net = File::open(format!("/run/netns/{}", host.netns))
            .map_err(|e| anyhow::anyhow!("--two-hosts: network namespace {}: {e}", host.netns))?;
        let net_fd = net.as_raw_fd();
        let plan = match &host.joined {
            Some((mnt, time)) => Plan::Join {
                mnt: mnt.as_raw_fd(),
                time: time.as_raw_fd(),
                cwd: current_dir()?,
            },
            None => Plan::Create(NewHost::prepare(host.clock_ahead_s)?),
        };
        // SAFETY: the closure runs in the forked child before exec and makes only
        // async-signal-safe system calls on data prepared before the fork.
        unsafe {
            cmd.pre_exec(move || {
                enter(net_fd, &plan).map_err(|what| {
                    let err = std::io::Error::last_os_error();
                    std::io::Error::new(err.kind(), format!("{what}: {err}"))
                })
            });
        }
        super::parent_death::die_with_launcher(&mut cmd);
        let child = cmd
            .stdin(std::process::Stdio::null())
            .spawn()
            .map_err(|e| anyhow::anyhow!("--two-hosts: cannot start the {what}: {e}"))?;
        drop(net);
        if host.joined.is_none() {
            let ns = |kind: &str| {
                File::open(format!("/proc/{}/ns/{kind}", child.id()))
                    .map_err(|e| anyhow::anyhow!("--two-hosts: the {what}'s {kind} namespace: {e}"))
            };
            host.joined = Some((ns("mnt")?, ns("time")?));
        }
        Ok(child)
    }
}

/// The launcher's working directory, for the processes that join a host.
fn current_dir() -> anyhow::Result<std::ffi::CString> {
    use std::os::unix::ffi::OsStrExt as _;
    let dir = std::env::current_dir()
        .map_err(|e| anyhow::anyhow!("--two-hosts: the working directory: {e}"))?;
    std::ffi::CString::new(dir.as_os_str().as_bytes()).map_err(|e| anyhow::anyhow!("{e}"))
}

impl Drop for Hosts {
    fn drop(&mut self) {
        for h in [&self.controller, &self.plant] {
            let _ = ip(&["netns", "del", &h.netns]);
        }
        if let Some(mut reaper) = self.reaper.take() {
            reaper.finish();
        }
    }
}

/// What the first process of a host does before exec, with every string prepared.
struct NewHost {
    root: std::ffi::CString,
    shm: std::ffi::CString,
    iox_root: std::ffi::CString,
    tmpfs: std::ffi::CString,
    mode: std::ffi::CString,
    offsets_path: std::ffi::CString,
    offsets: Vec<u8>,
    children_ns: std::ffi::CString,
}

impl NewHost {
    fn prepare(clock_ahead_s: i64) -> anyhow::Result<Self> {
        let c = |s: &str| std::ffi::CString::new(s).map_err(|e| anyhow::anyhow!("{e}"));
        let iox_root = funnelrt_shared::services::root_dir();
        std::fs::create_dir_all(&iox_root)
            .map_err(|e| anyhow::anyhow!("--two-hosts: cannot create {iox_root}: {e}"))?;
        Ok(Self {
            root: c("/")?,
            shm: c("/dev/shm")?,
            iox_root: c(&iox_root)?,
            tmpfs: c("tmpfs")?,
            mode: c("mode=1777")?,
            offsets_path: c("/proc/self/timens_offsets")?,
            offsets: format!("monotonic {clock_ahead_s} 0\n").into_bytes(),
            children_ns: c("/proc/self/ns/time_for_children")?,
        })
    }
}

/// How a process enters its host.
enum Plan {
    /// The host's first process: new mount and time namespaces.
    Create(NewHost),
    /// A later process: join the first one's, and return to the launcher's working directory
    /// (joining a mount namespace moves to its root).
    Join {
        mnt: RawFd,
        time: RawFd,
        cwd: std::ffi::CString,
    },
}

/// In the child before exec: joins the network namespace, then creates or joins the host's
/// mount and time namespaces. Returns what failed (errno is set).
fn enter(net: RawFd, plan: &Plan) -> Result<(), &'static str> {
    // SAFETY (whole function): raw system calls on valid descriptors and NUL-terminated
    // strings prepared before the fork; no allocation.
    unsafe {
        if libc::setns(net, libc::CLONE_NEWNET) != 0 {
            return Err("setns(network)");
        }
        match plan {
            Plan::Join { mnt, time, cwd } => {
                if libc::setns(*time, libc::CLONE_NEWTIME) != 0 {
                    return Err("setns(time)");
                }
                if libc::setns(*mnt, libc::CLONE_NEWNS) != 0 {
                    return Err("setns(mount)");
                }
                if libc::chdir(cwd.as_ptr()) != 0 {
                    return Err("chdir");
                }
            }
            Plan::Create(h) => {
                if libc::unshare(libc::CLONE_NEWNS | libc::CLONE_NEWTIME) != 0 {
                    return Err("unshare(mount, time)");
                }
                let none = std::ptr::null();
                let flags = libc::MS_REC | libc::MS_PRIVATE;
                if libc::mount(none, h.root.as_ptr(), none, flags, none.cast()) != 0 {
                    return Err("mount --make-rprivate /");
                }
                for target in [&h.shm, &h.iox_root] {
                    let (src, data) = (h.tmpfs.as_ptr(), h.mode.as_ptr().cast());
                    if libc::mount(src, target.as_ptr(), src, 0, data) != 0 {
                        return Err("mount tmpfs");
                    }
                }
                let fd = libc::open(h.offsets_path.as_ptr(), libc::O_WRONLY);
                if fd < 0 {
                    return Err("open /proc/self/timens_offsets");
                }
                let n = libc::write(fd, h.offsets.as_ptr().cast(), h.offsets.len());
                libc::close(fd);
                if n != h.offsets.len() as isize {
                    return Err("write /proc/self/timens_offsets");
                }
                let fd = libc::open(h.children_ns.as_ptr(), libc::O_RDONLY);
                if fd < 0 || libc::setns(fd, libc::CLONE_NEWTIME) != 0 {
                    return Err("setns(time_for_children)");
                }
                libc::close(fd);
            }
        }
    }
    Ok(())
}

/// Which side a [`Side`] value names, for messages.
impl Side {
    /// `controller` or `plant`.
    pub fn name(self) -> &'static str {
        match self {
            Side::Controller => "controller",
            Side::Plant => "plant",
        }
    }
}
