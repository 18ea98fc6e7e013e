//! Claims: which task is running a run, so that two tasks sharing a run store (the jobs of
//! one `astrea experiment`, two invocations on one machine, Slurm array tasks on several nodes)
//! never run the same run at once.
//!
//! A claim is `claim.json` in the run's directory, created exclusively (`O_CREAT | O_EXCL`,
//! atomic on local file systems and on NFS v3 and later), holding the holder's host, pid, Slurm
//! job and start time. Its holder rewrites it every [`REFRESH`]. A claim is live while it is
//! younger than [`STALE`] and, when it names this host, its process is alive; a task killed by
//! the scheduler (time limit, preemption) stops refreshing, and after [`STALE`] the next task
//! takes the run over and runs it from the start. Completion itself is the controller's atomic
//! rename of `run.json`, so a run is never half-finished.

use std::io::Write as _;
use std::path::{Path, PathBuf};
use std::time::{Duration, SystemTime};

use anyhow::Context;
use serde::{Deserialize, Serialize};

/// The claim file in a run's directory.
pub const CLAIM_JSON: &str = "claim.json";

/// How often a holder refreshes its claim.
pub const REFRESH: Duration = Duration::from_secs(20);

/// A claim not refreshed for this long is stale (its holder is gone).
pub const STALE: Duration = Duration::from_secs(120);

/// Who holds a claim.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct Holder {
    pub host: String,
    /// Process id on that host.
    pub pid: u32,
    /// `SLURM_JOB_ID` (and `_SLURM_ARRAY_TASK_ID`) when run by Slurm.
    pub slurm_job: Option<String>,
}

impl Holder {
    /// This process.
    pub fn me() -> Holder {
        let job = std::env::var("SLURM_JOB_ID").ok();
        let task = std::env::var("SLURM_ARRAY_TASK_ID").ok();
        Holder {
            host: host_name(),
            pid: std::process::id(),
            slurm_job: job.map(|j| task.map_or_else(|| j.clone(), |t| format!("{j}_{t}"))),
        }
    }
}

/// This machine's host name.
pub fn host_name() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .map(|s| s.trim().to_owned())
        .unwrap_or_else(|_| "unknown".to_owned())
}

/// A held claim; dropping it releases the run.
#[derive(Debug)]
pub struct Claim {
    path: PathBuf,
    refreshed: std::time::Instant,
}

/// The live holder of `dir`'s run, if any (a stale or unreadable claim is no holder).
pub fn live_holder(dir: &Path) -> Option<Holder> {
    let path = dir.join(CLAIM_JSON);
    let age = std::fs::metadata(&path)
        .and_then(|m| m.modified())
        .ok()
        .and_then(|t| SystemTime::now().duration_since(t).ok())
        .unwrap_or_default();
    let holder: Holder = serde_json::from_str(&std::fs::read_to_string(&path).ok()?).ok()?;
    let alive_here =
        holder.host != host_name() || Path::new(&format!("/proc/{}", holder.pid)).exists();
    (age < STALE && alive_here).then_some(holder)
}

impl Claim {
    /// Claims `dir`'s run for this process: `Ok(None)` when a live task holds it. A stale claim
    /// is taken over.
    pub fn acquire(dir: &Path) -> anyhow::Result<Option<Claim>> {
        std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
        let path = dir.join(CLAIM_JSON);
        let me = Holder::me();
        for _ in 0..2 {
            match std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(serde_json::to_string(&me)?.as_bytes())
                        .with_context(|| format!("cannot write {}", path.display()))?;
                    return Ok(Some(Claim {
                        path,
                        refreshed: std::time::Instant::now(),
                    }));
                }
                Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                    if live_holder(dir).is_some() {
                        return Ok(None);
                    }
                    // Stale: its holder is gone. Remove it and try once more (another task may
                    // win the race; then it is live and we step back).
                    let _ = std::fs::remove_file(&path);
                }
                Err(e) => {
                    return Err(e).with_context(|| format!("cannot create {}", path.display()));
                }
            }
        }
        Ok(None)
    }

    /// Rewrites the claim if [`REFRESH`] has passed, so that it stays live.
    pub fn refresh(&mut self) {
        if self.refreshed.elapsed() >= REFRESH {
            let _ = std::fs::write(
                &self.path,
                serde_json::to_string(&Holder::me()).unwrap_or_default(),
            );
            self.refreshed = std::time::Instant::now();
        }
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        let _ = std::fs::remove_file(&self.path);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_live_claim_excludes_a_second_holder_and_a_dead_one_is_taken_over() {
        let dir = tempfile::tempdir().unwrap();
        let first = Claim::acquire(dir.path()).unwrap().expect("free");
        assert_eq!(
            live_holder(dir.path()).map(|h| h.pid),
            Some(std::process::id())
        );
        assert!(
            Claim::acquire(dir.path()).unwrap().is_none(),
            "held by a live process"
        );
        drop(first);
        assert!(!dir.path().join(CLAIM_JSON).exists(), "released on drop");
        // A claim by a process of this host that is gone (pid beyond pid_max) is stale at once.
        let dead = Holder {
            host: host_name(),
            pid: 4_194_305,
            slurm_job: Some("7_3".into()),
        };
        std::fs::write(
            dir.path().join(CLAIM_JSON),
            serde_json::to_string(&dead).unwrap(),
        )
        .unwrap();
        assert_eq!(live_holder(dir.path()), None);
        assert!(Claim::acquire(dir.path()).unwrap().is_some());
        // Another host's claim is live until it is STALE old.
        let other = Holder {
            host: "node-17".into(),
            pid: 1,
            slurm_job: None,
        };
        let path = dir.path().join(CLAIM_JSON);
        std::fs::write(&path, serde_json::to_string(&other).unwrap()).unwrap();
        assert_eq!(live_holder(dir.path()), Some(other));
        let old = SystemTime::now() - STALE - Duration::from_secs(1);
        std::fs::File::options()
            .write(true)
            .open(&path)
            .unwrap()
            .set_modified(old)
            .unwrap();
        assert_eq!(live_holder(dir.path()), None);
        assert!(Claim::acquire(dir.path()).unwrap().is_some());
    }
}
