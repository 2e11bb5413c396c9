//! Children that do not outlive the launcher: every process `funnelrt run` starts (controller,
//! plant, the bridges of `--two-hosts`) asks the kernel for SIGTERM when the launcher dies
//! (`prctl(PR_SET_PDEATHSIG)`), so a SIGKILLed launcher leaves no process behind; SIGTERM
//! rather than SIGKILL, so that each child still ends its loop and writes its log and report.
//! The signal is tied to the thread that started the child: the launcher starts every child
//! from its main thread, which lives as long as the launcher.

use std::os::unix::process::CommandExt as _;
use std::process::Command;

/// Makes the child of `cmd` receive SIGTERM when the launcher (the calling process) dies; a
/// launcher that died before the child set this up is noticed (the parent is no longer it)
/// and the child ends at once.
pub fn die_with_launcher(cmd: &mut Command) {
    // SAFETY: getpid is async-signal-safe; called before the fork.
    let launcher = unsafe { libc::getpid() };
    // SAFETY: the closure runs in the forked child before exec and makes only
    // async-signal-safe system calls (prctl, getppid, raise).
    unsafe {
        cmd.pre_exec(move || {
            if libc::prctl(
                libc::PR_SET_PDEATHSIG,
                libc::SIGTERM as libc::c_ulong,
                0,
                0,
                0,
            ) != 0
            {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != launcher {
                libc::raise(libc::SIGTERM);
            }
            Ok(())
        });
    }
}
