//! The managed cores' safe state, written through sysfs. This is the one implementation behind
//! the plant's guard ([`SysfsPlant`](super::SysfsPlant)'s `enter_safe_state` and every failed
//! `apply`), the plant's open-failure path, and the launcher's fail-safe when the controller dies.
//!
//! Per managed CPU, in the order given:
//!
//! 1. **Online.** `1` is written to `cpuN/online` and checked against the kernel's online mask
//!    (`cpu/online`; where there is none, `cpuN/online` is read back). A CPU without an `online`
//!    file cannot be hotplugged, so it is online already.
//! 2. **At its lowest operating point.** Its cap `cpufreq/scaling_max_freq` is set to the lowest
//!    operating point and read back: a value above the one written means the cap did not hold
//!    (below it is fine: the kernel may hold it lower for its own limits). The lowest is the
//!    operating-point table's when one is given (the plant passes its own), else the CPU's own:
//!    the smallest of `scaling_available_frequencies`, or `cpuinfo_min_freq` when that file is
//!    absent (drivers without a frequency table do not list one; the hardware minimum is always
//!    a cap the kernel accepts). A list that is present but unreadable or empty is an error, not
//!    a reason to fall back.
//! 3. **Unless it shares a policy with an unmanaged CPU.** A CPU whose `cpufreq/related_cpus`
//!    includes a CPU that is not managed has its cap set to the top instead (the table's
//!    highest, else the largest of `scaling_available_frequencies`, else `cpuinfo_max_freq`):
//!    the cap belongs to the policy, and capping it would throttle ASTREA's own core 0. Without
//!    `related_cpus` a CPU is its own policy; if the file cannot be read or parsed, the CPU is
//!    capped at the lowest anyway (thermal safety first) and the error says so.
//! 4. **Offline when the cap cannot be written.** If its lowest (or top) frequency cannot be
//!    found, or the cap cannot be written or does not hold, `0` is written to `online`, checked
//!    as in step 1.
//!
//! Every CPU is attempted even when one fails. The [`SafeStateReport`] says per CPU what was set
//! and lists every error, each naming its file and what to do.
//!
//! ```
//! # fn main() {
//! # let dir = std::env::temp_dir().join(format!("astrea-safe-state-doc-{}", std::process::id()));
//! # let cpu1 = dir.join("sys/devices/system/cpu/cpu1");
//! # std::fs::create_dir_all(cpu1.join("cpufreq")).unwrap();
//! # std::fs::write(cpu1.join("online"), "0\n").unwrap();
//! # std::fs::write(cpu1.join("cpufreq/scaling_max_freq"), "2000000\n").unwrap();
//! # std::fs::write(cpu1.join("cpufreq/scaling_available_frequencies"), "1000000 2000000\n").unwrap();
//! use thermal_plant::sysfs::{SafeSetting, write_safe_state};
//!
//! let report = write_safe_state(&dir, &[1], &[]);
//! assert!(report.errors.is_empty());
//! assert_eq!(report.cpus[0].set, SafeSetting::Capped { khz: 1_000_000 });
//! assert_eq!(report.cpus[0].to_string(), "cpu1: capped at 1000000 kHz");
//! # std::fs::remove_dir_all(&dir).unwrap();
//! # }
//! ```

use std::collections::BTreeSet;
use std::fmt;
use std::path::{Path, PathBuf};

use super::{SysfsError, parse_cpulist, parse_list_u32, parse_u32, read, set_online, write};

/// What the safe state set on one managed CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SafeSetting {
    /// Its cap is at the lowest operating point, and it was put online (an error says so if the
    /// kernel refused).
    Capped {
        /// The cap written, kHz.
        khz: u32,
    },
    /// Its cap is at the top, because its cpufreq policy also drives a CPU that is not managed.
    KeptAtTop {
        /// The cap written, kHz.
        khz: u32,
        /// The first unmanaged CPU of its `related_cpus`.
        shared_with: usize,
    },
    /// Taken offline, because its frequency could not be capped.
    Offline,
    /// Neither capped nor offline: the errors say why and what to do.
    NotSafe,
}

impl SafeSetting {
    /// Whether the CPU ended in its safe state (capped, kept at the top, or offline).
    pub fn is_safe(self) -> bool {
        self != SafeSetting::NotSafe
    }
}

impl fmt::Display for SafeSetting {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SafeSetting::Capped { khz } => write!(f, "capped at {khz} kHz"),
            SafeSetting::KeptAtTop { khz, shared_with } => write!(
                f,
                "kept at the top, {khz} kHz, because it shares a cpufreq policy with unmanaged CPU {shared_with}"
            ),
            SafeSetting::Offline => {
                write!(f, "taken offline, because its frequency cannot be capped")
            }
            SafeSetting::NotSafe => write!(f, "neither capped nor offline"),
        }
    }
}

/// One managed CPU and what the safe state set on it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SafeCpu {
    /// The logical CPU number.
    pub cpu: usize,
    /// What was set.
    pub set: SafeSetting,
}

impl fmt::Display for SafeCpu {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "cpu{}: {}", self.cpu, self.set)
    }
}

/// A file the safe state could not read or write, and what to do about it.
#[derive(Debug, thiserror::Error)]
#[error("cpu{cpu}: {error}; {what_to_do}")]
pub struct SafeStateError {
    /// The logical CPU number.
    pub cpu: usize,
    /// What failed; it names the file.
    pub error: SysfsError,
    /// What became of the CPU, and what to do.
    pub what_to_do: String,
}

/// The outcome of [`write_safe_state`].
#[derive(Debug, Default)]
pub struct SafeStateReport {
    /// One entry per managed CPU, in the order given.
    pub cpus: Vec<SafeCpu>,
    /// Every error met, in the order met; empty when every file was written as asked.
    pub errors: Vec<SafeStateError>,
}

impl SafeStateReport {
    /// Whether every managed CPU ended capped, kept at the top or offline (there may still be
    /// errors, e.g. a capped CPU that refused to come online).
    pub fn all_safe(&self) -> bool {
        self.cpus.iter().all(|c| c.set.is_safe())
    }
}

/// Puts every CPU of `managed_cpus` in the safe state under `root` (`<root>/sys/devices/system/cpu`),
/// following the rules of this module. `opp_khz` is the operating-point table, if one is
/// configured (its lowest and highest are used for every CPU); empty means each CPU's own
/// frequencies.
pub fn write_safe_state(root: &Path, managed_cpus: &[usize], opp_khz: &[u32]) -> SafeStateReport {
    let cpu_root = root.join("sys/devices/system/cpu");
    let mask = cpu_root.join("online");
    let mut writer = Writer {
        mask: mask.is_file().then_some(mask),
        cpu_root,
        managed: managed_cpus.iter().copied().collect(),
        opp_khz,
        errors: Vec::new(),
    };
    let cpus = managed_cpus
        .iter()
        .map(|&cpu| SafeCpu {
            cpu,
            set: writer.cpu(cpu),
        })
        .collect();
    SafeStateReport {
        cpus,
        errors: writer.errors,
    }
}

struct Writer<'a> {
    cpu_root: PathBuf,
    mask: Option<PathBuf>,
    managed: BTreeSet<usize>,
    opp_khz: &'a [u32],
    errors: Vec<SafeStateError>,
}

/// Which end of the operating points a CPU's cap goes to.
#[derive(Clone, Copy)]
enum End {
    Lowest,
    Top,
}

impl Writer<'_> {
    fn fail(&mut self, cpu: usize, error: SysfsError, what_to_do: impl Into<String>) {
        self.errors.push(SafeStateError {
            cpu,
            error,
            what_to_do: what_to_do.into(),
        });
    }

    fn cpu(&mut self, cpu: usize) -> SafeSetting {
        let dir = self.cpu_root.join(format!("cpu{cpu}"));
        if !dir.is_dir() {
            self.fail(
                cpu,
                SysfsError::MissingFile { path: dir },
                "this machine has no such CPU: remove it from the managed CPUs",
            );
            return SafeSetting::NotSafe;
        }
        // 1. Online first: an offline CPU may have no cpufreq files.
        let online = dir.join("online");
        let hotplug = online.exists();
        if hotplug {
            if let Err(e) = set_online(&online, self.mask.as_deref(), cpu, true) {
                self.fail(
                    cpu,
                    e,
                    "it may stay offline (safe, but its load moves to the other cores): let \
                     ASTREA write the file (root) and check that the kernel can bring this CPU \
                     online",
                );
            }
        }
        // 2.–3. The cap: the lowest, or the top if the policy drives an unmanaged CPU.
        let freq = dir.join("cpufreq");
        let cap = freq.join("scaling_max_freq");
        let shared_with = self.unmanaged_in_policy(cpu, &freq);
        let end = if shared_with.is_some() {
            End::Top
        } else {
            End::Lowest
        };
        let capped = self
            .frequency(&freq, end)
            .and_then(|khz| write_cap(&cap, khz).map(|()| khz));
        let err = match capped {
            Ok(khz) => {
                return match shared_with {
                    Some(n) => SafeSetting::KeptAtTop {
                        khz,
                        shared_with: n,
                    },
                    None => SafeSetting::Capped { khz },
                };
            }
            Err(e) => e,
        };
        // 4. Offline instead.
        self.offline_instead(cpu, err, hotplug, &online, &cap)
    }

    /// Step 4, for a CPU whose cap could not be written (`err`): takes it offline through its
    /// `online` file (if the kernel can `hotplug` it); each failure is reported with what to
    /// do about it.
    fn offline_instead(
        &mut self,
        cpu: usize,
        err: SysfsError,
        hotplug: bool,
        online: &Path,
        cap: &Path,
    ) -> SafeSetting {
        let offline = if hotplug {
            set_online(online, self.mask.as_deref(), cpu, false)
        } else {
            Err(SysfsError::MissingFile {
                path: online.to_path_buf(),
            })
        };
        match offline {
            Ok(()) => {
                self.fail(
                    cpu,
                    err,
                    "its frequency cannot be capped, so it was taken offline instead (safe, but \
                     its load moves to the other cores): fix this file to keep it online",
                );
                SafeSetting::Offline
            }
            Err(off) => {
                self.fail(
                    cpu,
                    err,
                    "its frequency cannot be capped, and it cannot be taken offline instead \
                     (next error)",
                );
                let why = if hotplug {
                    "it cannot be taken offline"
                } else {
                    "the kernel cannot hotplug this CPU"
                };
                self.fail(
                    cpu,
                    off,
                    format!(
                        "{why}, so it is neither capped nor offline: cap it by hand (write its \
                         lowest frequency to {}) or stop its load",
                        cap.display()
                    ),
                );
                SafeSetting::NotSafe
            }
        }
    }

    /// The first CPU that shares `cpu`'s cpufreq policy and is not managed, if any.
    fn unmanaged_in_policy(&mut self, cpu: usize, freq: &Path) -> Option<usize> {
        let path = freq.join("related_cpus");
        if !path.exists() {
            return None;
        }
        match read(&path).and_then(|text| parse_cpulist(&path, &text)) {
            Ok(related) => related.into_iter().find(|n| !self.managed.contains(n)),
            Err(e) => {
                self.fail(
                    cpu,
                    e,
                    "capped at the lowest anyway: if its policy also drives an unmanaged CPU \
                     (ASTREA's core 0), that CPU is throttled too until this file is fixed",
                );
                None
            }
        }
    }

    /// The lowest or top frequency for a CPU's cap, kHz.
    fn frequency(&self, freq: &Path, end: End) -> Result<u32, SysfsError> {
        let pick = |list: &[u32]| match end {
            End::Lowest => list.iter().copied().min(),
            End::Top => list.iter().copied().max(),
        };
        if let Some(khz) = pick(self.opp_khz) {
            return Ok(khz);
        }
        let available = freq.join("scaling_available_frequencies");
        if available.exists() {
            let text = read(&available)?;
            return pick(&parse_list_u32(&available, &text)?).ok_or(SysfsError::Parse {
                path: available,
                content: text,
            });
        }
        let path = freq.join(match end {
            End::Lowest => "cpuinfo_min_freq",
            End::Top => "cpuinfo_max_freq",
        });
        parse_u32(&path, &read(&path)?)
    }
}

/// Writes `khz` as the cap and checks that it holds (reads back at most `khz`).
fn write_cap(path: &Path, khz: u32) -> Result<(), SysfsError> {
    write(path, &khz.to_string())?;
    let back = parse_u32(path, &read(path)?)?;
    if back > khz {
        return Err(SysfsError::CapNotHeld {
            path: path.to_path_buf(),
            written_khz: khz,
            read_khz: back,
        });
    }
    Ok(())
}

#[cfg(test)]
mod tests;
