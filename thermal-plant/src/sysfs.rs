//! `SysfsPlant`: drives a real Linux machine through sysfs (the backend is described in `docs/plant.md`).
//!
//! Under a configurable `root` (so tests run against a fake tree in a temporary directory):
//!
//! | what | file |
//! |---|---|
//! | hotplug | `sys/devices/system/cpu/cpuN/online` (`0`/`1`) |
//! | frequency cap | `sys/devices/system/cpu/cpuN/cpufreq/scaling_max_freq` (kHz) |
//! | operating points | `…/cpufreq/scaling_available_frequencies` (kHz, space-separated) |
//! | frequency domains | `…/cpufreq/related_cpus` (cpus sharing one policy) |
//! | kernel online mask | `sys/devices/system/cpu/online` (cpulist, e.g. `0-15`), if present |
//! | temperatures | `sys/class/thermal/thermal_zoneK/temp` (m°C) |
//!
//! A core's operating point is applied as its `scaling_max_freq` (the load keeps it there).
//! Hotplug is verified after each write against the kernel's online mask (or by reading the
//! core's `online` back when the mask is absent): a core that stays online is an error. Every
//! file is checked before it is written (missing, not a regular file, or read-only mode bits
//! are errors with the path): running as root would otherwise write through a read-only mode.
//!
//! The plant opens in the safe state, and every failed `apply` leaves it there; a failed `open`
//! writes it too, as far as the files allow. The safe state is [`write_safe_state`] (see
//! [`safe_state`] for its rules, shared with the launcher's fail-safe): each managed core online
//! at the lowest operating point, a core whose cpufreq policy also drives an unmanaged CPU at the
//! top, and a core whose frequency cannot be capped offline.
//! `step` does nothing (the caller sleeps the control period); mission time is the monotonic
//! clock since `open`.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::time::Instant;

use serde::{Deserialize, Serialize};

use super::{CoreSetting, Plant, PlantError};

pub mod safe_state;
pub use safe_state::{SafeCpu, SafeSetting, SafeStateError, SafeStateReport, write_safe_state};

/// Configuration of the sysfs backend.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SysfsConfig {
    /// Root the `sys/` tree is found under. Default `/`.
    pub root: PathBuf,
    /// Logical CPUs the controller manages. Default 1–15 (core 0 is ASTREA's).
    pub managed_cpus: Vec<usize>,
    /// Thermal zones to read; empty means every `thermal_zone*` found. Default empty.
    pub thermal_zones: Vec<usize>,
    /// Operating points, kHz, ascending; empty means the first managed CPU's
    /// `scaling_available_frequencies`. Every managed CPU must offer every point. Default empty.
    pub opp_khz: Vec<u32>,
    /// Thermal limit, °C. Default 57 (the paper's flight limit).
    pub limit_c: f64,
    /// Control period the caller sleeps, s. Default 1.
    pub control_period_s: f64,
}

impl Default for SysfsConfig {
    fn default() -> Self {
        SysfsConfig {
            root: PathBuf::from("/"),
            managed_cpus: (1..16).collect(),
            thermal_zones: Vec::new(),
            opp_khz: Vec::new(),
            limit_c: 57.0,
            control_period_s: 1.0,
        }
    }
}

impl SysfsConfig {
    /// Refuses a `root` with no CPU tree under it (a mistyped or unmounted root), so that the
    /// error names the root rather than the first CPU file it lacks. Reads nothing else.
    pub fn check_root(&self) -> Result<(), SysfsError> {
        let cpus = self.root.join(CPU_DIR);
        if cpus.is_dir() {
            Ok(())
        } else {
            Err(SysfsError::NoCpuTree {
                root: self.root.clone(),
                cpus,
            })
        }
    }

    /// Refuses values no machine could be driven with: no managed CPU, a limit that is not a
    /// number, a control period that is not a positive number of seconds. Reads no file.
    pub fn check_values(&self) -> Result<(), SysfsError> {
        if self.managed_cpus.is_empty() {
            return Err(SysfsError::Config("[sysfs] managed_cpus is empty".into()));
        }
        if !self.limit_c.is_finite() {
            return Err(SysfsError::Config(format!(
                "[sysfs] limit_c = {}: must be a finite temperature in °C",
                self.limit_c
            )));
        }
        if !(self.control_period_s.is_finite() && self.control_period_s > 0.0) {
            return Err(SysfsError::Config(format!(
                "[sysfs] control_period_s = {}: must be a positive number of seconds",
                self.control_period_s
            )));
        }
        Ok(())
    }
}

/// Where the CPUs are under a sysfs root.
pub const CPU_DIR: &str = "sys/devices/system/cpu";

/// Errors of the sysfs backend; each names the file involved.
#[derive(Debug, thiserror::Error)]
pub enum SysfsError {
    /// The root holds no CPU tree.
    #[error(
        "[sysfs] root {root}: {cpus} is not a directory (the root is the directory that holds sys/: \
         / on the payload, a twin's or a test's tree elsewhere)"
    )]
    #[expect(missing_docs)]
    NoCpuTree { root: PathBuf, cpus: PathBuf },
    /// A file the backend needs does not exist.
    #[error("{path}: missing (is this kernel built with cpufreq, CPU hotplug and thermal zones?)")]
    #[expect(missing_docs)]
    MissingFile { path: PathBuf },
    /// A file the backend must write cannot be written.
    #[error("{path}: not writable ({reason})")]
    #[expect(missing_docs)]
    NotWritable {
        path: PathBuf,
        /// Why.
        reason: String,
    },
    /// Reading or writing failed.
    #[error("{path}: {source}")]
    #[expect(missing_docs)]
    Io {
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A file's content is not what the kernel writes there.
    #[error("{path}: cannot parse {content:?}")]
    #[expect(missing_docs)]
    Parse {
        path: PathBuf,
        /// What it contained.
        content: String,
    },
    /// No thermal zone was found.
    #[error("{path}: no thermal_zone* directories")]
    NoThermalZones {
        /// The thermal class directory.
        path: PathBuf,
    },
    /// An operating point of the table is not offered by a CPU, or a CPU's frequency cap reads
    /// back outside the table.
    #[error("{path}: frequency {freq_khz} kHz is not in the operating-point table")]
    FrequencyNotInTable {
        /// The file that lacks (or holds) the frequency.
        path: PathBuf,
        /// The frequency, kHz.
        freq_khz: u32,
    },
    /// A core did not take the hotplug state that was written.
    #[error("{path}: core refused to go {}", if *wanted_online { "online" } else { "offline" })]
    HotplugRefused {
        /// The core's `online` file.
        path: PathBuf,
        /// The state asked for.
        wanted_online: bool,
    },
    /// A frequency cap reads back above the value written: it did not hold.
    #[error("{path}: wrote {written_khz} kHz, reads back {read_khz} kHz")]
    CapNotHeld {
        /// The `scaling_max_freq` file.
        path: PathBuf,
        /// The cap written, kHz.
        written_khz: u32,
        /// What it reads back, kHz.
        read_khz: u32,
    },
    /// `apply` got the wrong number of settings.
    #[error("expected one setting per managed core ({expected}), got {got}")]
    WrongSettingCount {
        /// Managed cores.
        expected: usize,
        /// Settings given.
        got: usize,
    },
    /// An operating-point index outside the table.
    #[error("operating point {index} is outside the table of {count}")]
    OppOutOfRange {
        /// The index asked for.
        index: usize,
        /// Table length.
        count: usize,
    },
    /// The configuration is unusable.
    #[error("invalid sysfs config: {0}")]
    Config(String),
}

#[derive(Debug, Clone)]
struct Cpu {
    online: PathBuf,
    max_freq: PathBuf,
    /// Indices (into the managed list) of the managed CPUs sharing this CPU's policy.
    domain: Vec<usize>,
    /// The policy also drives a CPU we do not manage (e.g. ASTREA's core 0): held at the top.
    domain_has_unmanaged: bool,
}

/// A real Linux machine behind the [`Plant`] trait.
#[derive(Debug)]
pub struct SysfsPlant {
    cfg: SysfsConfig,
    cpus: Vec<Cpu>,
    opp_khz: Vec<u32>,
    zones: Vec<PathBuf>,
    online_mask: Option<PathBuf>,
    settings: Vec<CoreSetting>,
    /// What was last written per managed CPU (online, kHz); `None` forces a write.
    written: Vec<Option<(bool, u32)>>,
    started: Instant,
}

impl SysfsPlant {
    /// Opens the machine: discovers files, checks them, and enters the safe state. On error
    /// the managed cores are put in the safe state as far as the files allow
    /// ([`write_safe_state`] with the configured table, if any); its own errors are logged, and
    /// the one returned is the one that made `open` fail.
    pub fn open(cfg: SysfsConfig) -> Result<SysfsPlant, SysfsError> {
        cfg.check_root()?;
        match Self::discover(cfg.clone()) {
            Ok(mut plant) => {
                plant.safe_state()?;
                Ok(plant)
            }
            Err(e) => {
                log_safe_state(&write_safe_state(
                    &cfg.root,
                    &cfg.managed_cpus,
                    &cfg.opp_khz,
                ));
                Err(e)
            }
        }
    }

    /// The machine as [`open`](Self::open) finds it (the files discovered and checked), with
    /// nothing written: for a shape and a check before a run (`--check-config`). Not to be
    /// driven: the cores are as they were, not in the safe state.
    pub fn probe(cfg: SysfsConfig) -> Result<SysfsPlant, SysfsError> {
        cfg.check_root()?;
        Self::discover(cfg)
    }

    fn discover(cfg: SysfsConfig) -> Result<SysfsPlant, SysfsError> {
        cfg.check_values()?;
        let cpu_root = cfg.root.join(CPU_DIR);
        let mut cpus = Vec::new();
        let mut related = Vec::new();
        let mut available = Vec::new();
        for &n in &cfg.managed_cpus {
            let dir = cpu_root.join(format!("cpu{n}"));
            let online = dir.join("online");
            let max_freq = dir.join("cpufreq/scaling_max_freq");
            check_writable(&online)?;
            check_writable(&max_freq)?;
            let avail_path = dir.join("cpufreq/scaling_available_frequencies");
            let freqs: Vec<u32> = parse_list_u32(&avail_path, &read(&avail_path)?)?;
            available.push((avail_path, freqs));
            let rel_path = dir.join("cpufreq/related_cpus");
            related.push(if rel_path.exists() {
                parse_cpulist(&rel_path, &read(&rel_path)?)?
            } else {
                BTreeSet::from([n])
            });
            cpus.push(Cpu {
                online,
                max_freq,
                domain: Vec::new(),
                domain_has_unmanaged: false,
            });
        }
        link_domains(&cfg.managed_cpus, &related, &mut cpus);
        let opp_khz = operating_points(&cfg, &available)?;
        let zones = discover_zones(&cfg)?;
        let mask = cpu_root.join("online");
        let n = cpus.len();
        Ok(SysfsPlant {
            online_mask: mask.is_file().then_some(mask),
            settings: vec![CoreSetting::SAFE; n],
            written: vec![None; n],
            cpus,
            opp_khz,
            zones,
            cfg,
            started: Instant::now(),
        })
    }

    /// The configuration.
    pub fn config(&self) -> &SysfsConfig {
        &self.cfg
    }

    /// The thermal-zone `temp` files read, in sensor order.
    pub fn zone_paths(&self) -> &[PathBuf] {
        &self.zones
    }

    fn write_online(&mut self, i: usize, online: bool) -> Result<(), SysfsError> {
        set_online(
            &self.cpus[i].online,
            self.online_mask.as_deref(),
            self.cfg.managed_cpus[i],
            online,
        )
    }

    fn write_freq(&mut self, i: usize, khz: u32) -> Result<(), SysfsError> {
        let path = self.cpus[i].max_freq.clone();
        write(&path, &khz.to_string())?;
        let back = parse_u32(&path, &read(&path)?)?;
        if !self.opp_khz.contains(&back) {
            return Err(SysfsError::FrequencyNotInTable {
                path,
                freq_khz: back,
            });
        }
        Ok(())
    }

    /// The frequency each managed CPU must run at: the highest requested by an online member of
    /// its policy, or the top if the policy also drives an unmanaged CPU.
    fn domain_freqs(&self, settings: &[CoreSetting]) -> Vec<u32> {
        let top = self.opp_khz.len() - 1;
        self.cpus
            .iter()
            .enumerate()
            .map(|(i, cpu)| {
                let idx = if cpu.domain_has_unmanaged {
                    top
                } else {
                    cpu.domain
                        .iter()
                        .filter(|&&j| settings[j].online)
                        .map(|&j| settings[j].opp_index)
                        .max()
                        .unwrap_or(settings[i].opp_index)
                };
                self.opp_khz[idx]
            })
            .collect()
    }

    fn write_settings(&mut self, settings: &[CoreSetting]) -> Result<(), SysfsError> {
        let freqs = self.domain_freqs(settings);
        // Online first, so the cpufreq files of those cores exist; caps next; offline last.
        for (i, s) in settings.iter().enumerate() {
            if s.online && self.written[i].is_none_or(|(on, _)| !on) {
                self.write_online(i, true)?;
            }
        }
        for (i, s) in settings.iter().enumerate() {
            if s.online && self.written[i].is_none_or(|(on, f)| !on || f != freqs[i]) {
                self.write_freq(i, freqs[i])?;
                self.written[i] = Some((true, freqs[i]));
            }
        }
        for (i, s) in settings.iter().enumerate() {
            if !s.online && self.written[i].is_none_or(|(on, _)| on) {
                self.write_online(i, false)?;
                self.written[i] = Some((false, freqs[i]));
            }
        }
        self.settings.copy_from_slice(settings);
        Ok(())
    }

    /// Writes the safe state ([`write_safe_state`] with this plant's table; it writes every
    /// file, trusting nothing written before) and updates the caches from what it set. Every
    /// error is logged; the first is returned.
    fn safe_state(&mut self) -> Result<(), SysfsError> {
        let report = write_safe_state(&self.cfg.root, &self.cfg.managed_cpus, &self.opp_khz);
        log_safe_state(&report);
        let failed: BTreeSet<usize> = report.errors.iter().map(|e| e.cpu).collect();
        for (i, c) in report.cpus.iter().enumerate() {
            self.settings[i] = CoreSetting::SAFE;
            self.written[i] = match c.set {
                // A CPU with an error (e.g. it refused to come online) is rewritten in full by
                // the next `apply`.
                SafeSetting::Capped { khz } | SafeSetting::KeptAtTop { khz, .. }
                    if !failed.contains(&c.cpu) =>
                {
                    Some((true, khz))
                }
                SafeSetting::Offline => {
                    self.settings[i].online = false;
                    // The cap of an offline core is written again when it comes back online.
                    Some((false, self.opp_khz[0]))
                }
                _ => None,
            };
        }
        report
            .errors
            .into_iter()
            .next()
            .map_or(Ok(()), |e| Err(e.error))
    }
}

/// Logs every error of a safe state, and what was set if not every CPU ended safe.
fn log_safe_state(report: &SafeStateReport) {
    for e in &report.errors {
        tracing::error!(error = %e, "safe state not fully written");
    }
    if !report.all_safe() {
        tracing::error!(
            cpus = ?report.cpus.iter().map(ToString::to_string).collect::<Vec<_>>(),
            "managed cores not all in the safe state"
        );
    }
}

impl Plant for SysfsPlant {
    fn num_managed_cores(&self) -> usize {
        self.cpus.len()
    }

    fn opp_table_khz(&self) -> &[u32] {
        &self.opp_khz
    }

    fn num_sensors(&self) -> usize {
        self.zones.len()
    }

    fn limit_c(&self) -> f64 {
        self.cfg.limit_c
    }

    fn control_period_s(&self) -> f64 {
        self.cfg.control_period_s
    }

    fn mission_time_s(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn read_sensors_c(&self) -> Result<Vec<f64>, PlantError> {
        let mut out = Vec::with_capacity(self.zones.len());
        for path in &self.zones {
            let text = read(path)?;
            let milli: i64 = text.trim().parse().map_err(|_| SysfsError::Parse {
                path: path.clone(),
                content: text.clone(),
            })?;
            out.push(milli as f64 / 1000.0);
        }
        Ok(out)
    }

    fn settings(&self) -> &[CoreSetting] {
        &self.settings
    }

    fn apply(&mut self, settings: &[CoreSetting]) -> Result<(), PlantError> {
        let count = self.opp_khz.len();
        let result = if settings.len() != self.cpus.len() {
            Err(SysfsError::WrongSettingCount {
                expected: self.cpus.len(),
                got: settings.len(),
            })
        } else if let Some(s) = settings.iter().find(|s| s.opp_index >= count) {
            Err(SysfsError::OppOutOfRange {
                index: s.opp_index,
                count,
            })
        } else {
            self.write_settings(settings)
        };
        if let Err(e) = result {
            // The original error is the one to report; the safe state is best effort.
            let _ = self.safe_state();
            return Err(e.into());
        }
        Ok(())
    }

    fn step(&mut self) -> Result<(), PlantError> {
        Ok(())
    }

    fn enter_safe_state(&mut self) -> Result<(), PlantError> {
        Ok(self.safe_state()?)
    }
}

/// Fills in each managed CPU's cpufreq domain (the managed CPUs of its `related_cpus`, by
/// index) and whether the domain also drives a CPU that is not managed.
fn link_domains(managed_cpus: &[usize], related: &[BTreeSet<usize>], cpus: &mut [Cpu]) {
    let managed: BTreeSet<usize> = managed_cpus.iter().copied().collect();
    for (i, rel) in related.iter().enumerate() {
        cpus[i].domain = managed_cpus
            .iter()
            .enumerate()
            .filter(|(_, n)| rel.contains(n))
            .map(|(j, _)| j)
            .collect();
        cpus[i].domain_has_unmanaged = rel.iter().any(|n| !managed.contains(n));
    }
}

/// The operating-point table: the configured one, or the first managed CPU's available
/// frequencies, sorted and deduplicated; refused if empty or if a managed CPU lacks one of its
/// frequencies. `available` holds each managed CPU's `scaling_available_frequencies` (path and
/// values), at least one.
fn operating_points(
    cfg: &SysfsConfig,
    available: &[(PathBuf, Vec<u32>)],
) -> Result<Vec<u32>, SysfsError> {
    let mut opp_khz = if cfg.opp_khz.is_empty() {
        available[0].1.clone()
    } else {
        cfg.opp_khz.clone()
    };
    opp_khz.sort_unstable();
    opp_khz.dedup();
    if opp_khz.is_empty() {
        return Err(SysfsError::Parse {
            path: available[0].0.clone(),
            content: String::new(),
        });
    }
    for (path, freqs) in available {
        if let Some(&missing) = opp_khz.iter().find(|f| !freqs.contains(f)) {
            return Err(SysfsError::FrequencyNotInTable {
                path: path.clone(),
                freq_khz: missing,
            });
        }
    }
    Ok(opp_khz)
}

fn discover_zones(cfg: &SysfsConfig) -> Result<Vec<PathBuf>, SysfsError> {
    let class = cfg.root.join("sys/class/thermal");
    let ids: Vec<usize> = if cfg.thermal_zones.is_empty() {
        let entries = std::fs::read_dir(&class).map_err(|e| io_err(&class, e))?;
        let mut ids: Vec<usize> = entries
            .filter_map(Result::ok)
            .filter_map(|e| {
                e.file_name()
                    .to_str()?
                    .strip_prefix("thermal_zone")?
                    .parse()
                    .ok()
            })
            .collect();
        ids.sort_unstable();
        ids
    } else {
        cfg.thermal_zones.clone()
    };
    if ids.is_empty() {
        return Err(SysfsError::NoThermalZones { path: class });
    }
    let zones: Vec<PathBuf> = ids
        .iter()
        .map(|k| class.join(format!("thermal_zone{k}/temp")))
        .collect();
    for z in &zones {
        let text = read(z)?;
        text.trim().parse::<i64>().map_err(|_| SysfsError::Parse {
            path: z.clone(),
            content: text.clone(),
        })?;
    }
    Ok(zones)
}

fn io_err(path: &Path, e: std::io::Error) -> SysfsError {
    if e.kind() == std::io::ErrorKind::NotFound {
        SysfsError::MissingFile {
            path: path.to_path_buf(),
        }
    } else {
        SysfsError::Io {
            path: path.to_path_buf(),
            source: e,
        }
    }
}

fn read(path: &Path) -> Result<String, SysfsError> {
    std::fs::read_to_string(path).map_err(|e| io_err(path, e))
}

/// Fails unless `path` is an existing regular file with a write permission bit set.
fn check_writable(path: &Path) -> Result<(), SysfsError> {
    let meta = std::fs::metadata(path).map_err(|e| io_err(path, e))?;
    let not_writable = |reason: &str| {
        Err(SysfsError::NotWritable {
            path: path.to_path_buf(),
            reason: reason.to_string(),
        })
    };
    if !meta.is_file() {
        return not_writable("not a regular file");
    }
    if meta.permissions().readonly() {
        return not_writable("read-only permissions");
    }
    Ok(())
}

fn write(path: &Path, value: &str) -> Result<(), SysfsError> {
    check_writable(path)?;
    std::fs::write(path, value).map_err(|e| io_err(path, e))
}

/// Writes CPU `cpu`'s hotplug file `path` and checks the state taken: against the kernel's
/// online `mask` when there is one, else by reading `path` back.
fn set_online(
    path: &Path,
    mask: Option<&Path>,
    cpu: usize,
    online: bool,
) -> Result<(), SysfsError> {
    write(path, if online { "1" } else { "0" })?;
    let actual = match mask {
        Some(mask) => parse_cpulist(mask, &read(mask)?)?.contains(&cpu),
        None => parse_u32(path, &read(path)?)? != 0,
    };
    if actual != online {
        return Err(SysfsError::HotplugRefused {
            path: path.to_path_buf(),
            wanted_online: online,
        });
    }
    Ok(())
}

fn parse_u32(path: &Path, text: &str) -> Result<u32, SysfsError> {
    text.trim().parse().map_err(|_| SysfsError::Parse {
        path: path.to_path_buf(),
        content: text.to_string(),
    })
}

fn parse_list_u32(path: &Path, text: &str) -> Result<Vec<u32>, SysfsError> {
    text.split_whitespace()
        .map(|t| parse_u32(path, t))
        .collect()
}

/// Parses the kernel's cpu lists: `0-3,8,10-11` (masks) or `0 1 2 3` (`related_cpus`).
fn parse_cpulist(path: &Path, text: &str) -> Result<BTreeSet<usize>, SysfsError> {
    let bad = || SysfsError::Parse {
        path: path.to_path_buf(),
        content: text.to_string(),
    };
    let mut set = BTreeSet::new();
    for token in text
        .split(|c: char| c == ',' || c.is_whitespace())
        .filter(|t| !t.is_empty())
    {
        let (a, b) = token.split_once('-').unwrap_or((token, token));
        let (a, b): (usize, usize) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        if a > b {
            return Err(bad());
        }
        set.extend(a..=b);
    }
    Ok(set)
}

#[cfg(any(test, feature = "fake-sysfs"))]
pub mod fake;
#[cfg(test)]
mod tests;
