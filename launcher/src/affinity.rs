//! CPU affinity and priority of a child: set in the child between `fork` and `exec` (so that no
//! thread of the child ever runs unpinned), then read back from the launcher, which logs a
//! warning for whatever the kernel refused (a negative nice value or SCHED_FIFO without
//! `CAP_SYS_NICE`). A refused priority is not fatal: the controller still runs, only without
//! its advantage on the shared core, and the warning says so.

use std::os::unix::process::CommandExt;
use std::process::Command;

use nix::libc;
use nix::sched::{CpuSet, sched_getaffinity, sched_setaffinity};
use nix::unistd::Pid;

use crate::config::Placement;

/// The CPUs this process may run on (the ones a child can be pinned to).
pub fn available_cpus() -> Vec<usize> {
    match sched_getaffinity(Pid::from_raw(0)) {
        Ok(set) => (0..CpuSet::count())
            .filter(|&i| set.is_set(i).unwrap_or(false))
            .collect(),
        // Without an answer, allow what the machine says it has.
        Err(_) => (0..std::thread::available_parallelism().map_or(1, |n| n.get())).collect(),
    }
}

/// Makes `cmd` apply `p` in the child before `exec`. Failures are ignored there (nothing may be
/// logged between fork and exec) and reported afterwards by [`check`].
pub fn apply_on_exec(cmd: &mut Command, p: &Placement) {
    let mut set = CpuSet::new();
    let mut pinned = false;
    for &cpu in &p.cpus {
        // Out-of-range CPUs were refused by the config check; skip rather than fail here.
        pinned |= set.set(cpu).is_ok();
    }
    let nice = p.nice;
    let fifo = p.fifo_priority;
    // SAFETY: the hook runs in the forked child before exec and calls only async-signal-safe
    // system calls (sched_setaffinity, setpriority, sched_setscheduler) on stack data; it
    // allocates nothing and takes no lock.
    unsafe {
        cmd.pre_exec(move || {
            if pinned {
                let _ = sched_setaffinity(Pid::from_raw(0), &set);
            }
            let _ = libc::setpriority(libc::PRIO_PROCESS, 0, nice);
            if fifo > 0 {
                let param = libc::sched_param {
                    sched_priority: fifo,
                };
                let _ = libc::sched_setscheduler(0, libc::SCHED_FIFO, &param);
            }
            Ok(())
        });
    }
}

/// What a child actually got, read back from the kernel.
#[derive(Debug, Clone, PartialEq, Eq)]
#[expect(missing_docs)]
pub struct Applied {
    /// CPUs it may run on.
    pub cpus: Vec<usize>,
    pub nice: i32,
    /// Whether it runs under SCHED_FIFO.
    pub fifo: bool,
}

/// Reads back the placement of `pid` and lists what differs from `p`, as warnings a user can act
/// on. Empty: everything was applied. A child that exited already gives no warnings.
pub fn check(pid: u32, p: &Placement) -> (Option<Applied>, Vec<String>) {
    let Ok(raw) = i32::try_from(pid) else {
        return (None, Vec::new());
    };
    let Ok(set) = sched_getaffinity(Pid::from_raw(raw)) else {
        return (None, Vec::new());
    };
    let cpus: Vec<usize> = (0..CpuSet::count())
        .filter(|&i| set.is_set(i).unwrap_or(false))
        .collect();
    // SAFETY: plain system calls on a pid, no pointers.
    let nice = unsafe { libc::getpriority(libc::PRIO_PROCESS, pid) };
    // SAFETY: as above.
    let policy = unsafe { libc::sched_getscheduler(raw) };
    let applied = Applied {
        cpus,
        nice,
        fifo: policy == libc::SCHED_FIFO,
    };
    let mut warnings = Vec::new();
    if !p.cpus.is_empty() {
        let mut want = p.cpus.clone();
        want.sort_unstable();
        want.dedup();
        if applied.cpus != want {
            warnings.push(format!(
                "CPU affinity {want:?} not applied (runs on {:?})",
                applied.cpus
            ));
        }
    }
    if applied.nice != p.nice {
        warnings.push(format!(
            "nice {} not permitted (runs at {}): give the launcher CAP_SYS_NICE or run it as root",
            p.nice, applied.nice
        ));
    }
    if p.fifo_priority > 0 && !applied.fifo {
        warnings.push(format!(
            "SCHED_FIFO priority {} not permitted (normal scheduler): give the launcher \
             CAP_SYS_NICE and an RLIMIT_RTPRIO, or set fifo_priority = 0",
            p.fifo_priority
        ));
    }
    (Some(applied), warnings)
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;
    use std::collections::BTreeMap;

    fn placement(cpus: Vec<usize>, nice: i32) -> Placement {
        Placement {
            cpus,
            nice,
            fifo_priority: 0,
            env: BTreeMap::new(),
            heartbeat_timeout_s: 1.0,
            startup_timeout_s: 1.0,
        }
    }

    #[test]
    fn a_child_is_pinned_and_niced_before_exec() {
        let cpu = available_cpus()[0];
        // Raising the nice value is always permitted.
        let p = placement(vec![cpu], 5);
        let mut cmd = Command::new("sleep");
        cmd.arg("5");
        apply_on_exec(&mut cmd, &p);
        let mut child = cmd.spawn().unwrap();
        let (applied, warnings) = check(child.id(), &p);
        child.kill().unwrap();
        child.wait().unwrap();
        let applied = applied.unwrap();
        assert_eq!(applied.cpus, vec![cpu]);
        assert_eq!(applied.nice, 5);
        assert!(warnings.is_empty(), "{warnings:?}");
    }

    #[test]
    fn this_process_runs_somewhere() {
        assert!(!available_cpus().is_empty());
    }
}
