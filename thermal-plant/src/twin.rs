//! The sysfs twin: the simulated plant behind a sysfs-shaped directory tree, so that the flight
//! path (`--plant sysfs`, the launcher's fail-safe) runs end to end without hardware, and a
//! payload engineer can rehearse a boot on a laptop (`astrea plant --scenario iss --twin DIR`).
//!
//! Under `root` it keeps, for every core of the simulated SoC (cpu0 is ASTREA's, reserved):
//! `sys/devices/system/cpu/cpuN/online`, `cpufreq/scaling_max_freq` (the cap the controller
//! writes), `scaling_cur_freq` (what the core runs at), `scaling_available_frequencies`,
//! `cpuinfo_min_freq`/`cpuinfo_max_freq` and `related_cpus` (the simulator's frequency
//! domains), and one `sys/class/thermal/thermal_zoneK/temp` (m°C) per simulated sensor. Each
//! [`SysfsTwin::step`] reads what the files say (online, cap), applies it to the simulator as a
//! kernel would (the cap rounded down to an operating point), advances one control period and
//! writes the new readings, each file replaced whole (a reader never sees half a value). A file
//! the twin cannot read back (say, mid-write by the controller) is taken as the safe setting.
//! A thermal zone whose directory is removed stays removed (a sensor the board lost): the twin
//! stops writing it, so that the controller's reaction to a vanished zone can be rehearsed.

use std::fs;
use std::path::{Path, PathBuf};

use crate::sysfs::SysfsConfig;
use crate::{CoreSetting, Plant, PlantError, SimPlant};

/// Why the twin could not write or read its tree.
#[derive(Debug, thiserror::Error)]
pub enum TwinError {
    /// A file of the tree could not be written.
    #[error("sysfs twin: cannot write {path}: {source}")]
    #[expect(missing_docs)]
    Write {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The simulator refused.
    #[error("sysfs twin: {0}")]
    Plant(#[from] PlantError),
}

/// The simulator and its tree.
#[derive(Debug)]
pub struct SysfsTwin {
    root: PathBuf,
    sim: SimPlant,
}

impl SysfsTwin {
    /// Writes the tree for `sim` under `root` (created if needed), with every core online at
    /// the top and the first readings.
    pub fn create(root: &Path, sim: SimPlant) -> Result<Self, TwinError> {
        let twin = Self {
            root: root.to_path_buf(),
            sim,
        };
        let soc = &twin.sim.config().soc;
        let table = twin.sim.opp_table_khz().to_vec();
        let (low, top) = (table[0], table[table.len() - 1]);
        let list: Vec<String> = table.iter().map(u32::to_string).collect();
        let domain = soc.domain_size.max(1);
        for cpu in 0..soc.num_cores {
            let first = cpu / domain * domain;
            let related: Vec<String> = (first..first + domain).map(|c| c.to_string()).collect();
            let dir = format!("cpu{cpu}/cpufreq");
            twin.put(&format!("cpu{cpu}/online"), "1")?;
            twin.put(&format!("{dir}/scaling_max_freq"), &top.to_string())?;
            twin.put(&format!("{dir}/scaling_cur_freq"), &top.to_string())?;
            twin.put(
                &format!("{dir}/scaling_available_frequencies"),
                &list.join(" "),
            )?;
            twin.put(&format!("{dir}/cpuinfo_min_freq"), &low.to_string())?;
            twin.put(&format!("{dir}/cpuinfo_max_freq"), &top.to_string())?;
            twin.put(&format!("{dir}/related_cpus"), &related.join(" "))?;
        }
        twin.write_readings(true)?;
        Ok(twin)
    }

    /// The configuration `--plant sysfs` needs to drive this twin.
    pub fn sysfs_config(&self) -> SysfsConfig {
        let soc = &self.sim.config().soc;
        SysfsConfig {
            root: self.root.clone(),
            managed_cpus: (soc.reserved_cores..soc.num_cores).collect(),
            limit_c: self.sim.limit_c(),
            control_period_s: self.sim.control_period_s(),
            ..SysfsConfig::default()
        }
    }

    /// The simulator.
    pub fn sim(&self) -> &SimPlant {
        &self.sim
    }

    /// One control period: the files' settings into the simulator, a step, the readings out.
    pub fn step(&mut self) -> Result<(), TwinError> {
        let table = self.sim.opp_table_khz().to_vec();
        let reserved = self.sim.config().soc.reserved_cores;
        let settings: Vec<CoreSetting> = (0..self.sim.num_managed_cores())
            .map(|i| self.setting(reserved + i, &table))
            .collect();
        self.sim.apply(&settings)?;
        self.sim.step()?;
        self.write_readings(false)
    }

    /// What core `cpu`'s files ask for; unreadable files mean the safe setting.
    fn setting(&self, cpu: usize, table: &[u32]) -> CoreSetting {
        let read = |rel: &str| -> Option<u64> {
            fs::read_to_string(self.cpu_path(cpu, rel))
                .ok()?
                .trim()
                .parse()
                .ok()
        };
        let online = read("online").is_none_or(|v| v != 0);
        let cap = read("cpufreq/scaling_max_freq").unwrap_or(u64::from(table[0]));
        let opp_index = table
            .iter()
            .rposition(|&f| u64::from(f) <= cap)
            .unwrap_or(0);
        CoreSetting { online, opp_index }
    }

    /// Writes the readings; `creating` makes the zones' directories, else a removed one is
    /// left removed.
    fn write_readings(&self, creating: bool) -> Result<(), TwinError> {
        let temps = self.sim.read_sensors_c()?;
        for (k, t) in temps.iter().enumerate() {
            let zone = self.root.join(format!("sys/class/thermal/thermal_zone{k}"));
            if !creating && !zone.is_dir() {
                continue;
            }
            write(
                &zone.join("temp"),
                &format!("{}", (t * 1000.0).round() as i64),
            )?;
        }
        let table = self.sim.opp_table_khz();
        let reserved = self.sim.config().soc.reserved_cores;
        for (i, s) in self.sim.settings().iter().enumerate() {
            let cur = if s.online { table[s.opp_index] } else { 0 };
            write(
                &self.cpu_path(reserved + i, "cpufreq/scaling_cur_freq"),
                &cur.to_string(),
            )?;
        }
        Ok(())
    }

    fn cpu_path(&self, cpu: usize, rel: &str) -> PathBuf {
        self.root
            .join(format!("sys/devices/system/cpu/cpu{cpu}/{rel}"))
    }

    fn put(&self, rel: &str, text: &str) -> Result<(), TwinError> {
        write(&self.root.join("sys/devices/system/cpu").join(rel), text)
    }
}

/// Writes a file whole or not at all (a temporary file renamed over it), as a reader of real
/// sysfs expects: a controller reading a temperature mid-write would otherwise see it empty.
fn write(path: &Path, text: &str) -> Result<(), TwinError> {
    let err = |source| TwinError::Write {
        path: path.to_path_buf(),
        source,
    };
    if let Some(dir) = path.parent() {
        fs::create_dir_all(dir).map_err(err)?;
    }
    let tmp = path.with_extension("twin-tmp");
    fs::write(&tmp, format!("{text}\n")).map_err(err)?;
    fs::rename(&tmp, path).map_err(err)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sysfs::SysfsPlant;
    use crate::{Scenario, peak_c};

    #[test]
    fn the_sysfs_backend_drives_the_simulator_through_the_twins_files() {
        let dir = tempfile::tempdir().unwrap();
        let mut twin =
            SysfsTwin::create(dir.path(), SimPlant::preset(Scenario::Iss, 3).unwrap()).unwrap();
        let mut plant = SysfsPlant::open(twin.sysfs_config()).unwrap();
        assert_eq!(plant.num_managed_cores(), twin.sim().num_managed_cores());
        assert_eq!(plant.num_sensors(), twin.sim().num_sensors());
        // The backend opens in the safe state: the twin's simulator follows the files.
        twin.step().unwrap();
        assert!(
            twin.sim()
                .settings()
                .iter()
                .all(|s| *s == CoreSetting::SAFE)
        );
        // All cores at the top through the files: the simulated SoC heats up, and the backend
        // reads the twin's temperatures.
        let top = plant.opp_table_khz().len() - 1;
        let before = peak_c(&plant.read_sensors_c().unwrap());
        plant
            .apply(&vec![
                CoreSetting {
                    online: true,
                    opp_index: top
                };
                plant.num_managed_cores()
            ])
            .unwrap();
        for _ in 0..120 {
            twin.step().unwrap();
        }
        assert!(
            twin.sim()
                .settings()
                .iter()
                .all(|s| s.opp_index == top && s.online)
        );
        let after = peak_c(&plant.read_sensors_c().unwrap());
        assert!(after > before + 1.0, "peak {before} → {after} °C");
        assert_eq!(
            fs::read_to_string(twin.cpu_path(1, "cpufreq/scaling_cur_freq"))
                .unwrap()
                .trim(),
            plant.opp_table_khz()[top].to_string()
        );
        // A core taken offline through its file is offline in the simulator.
        let mut s = vec![CoreSetting::SAFE; plant.num_managed_cores()];
        s[2].online = false;
        plant.apply(&s).unwrap();
        twin.step().unwrap();
        assert!(!twin.sim().settings()[2].online);
        assert_eq!(
            fs::read_to_string(twin.cpu_path(3, "cpufreq/scaling_cur_freq"))
                .unwrap()
                .trim(),
            "0"
        );
    }

    #[test]
    fn a_removed_zone_stays_removed_and_the_backend_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let mut twin =
            SysfsTwin::create(dir.path(), SimPlant::preset(Scenario::Iss, 3).unwrap()).unwrap();
        let plant = SysfsPlant::open(twin.sysfs_config()).unwrap();
        let zone = dir.path().join("sys/class/thermal/thermal_zone2");
        fs::remove_dir_all(&zone).unwrap();
        twin.step().unwrap();
        twin.step().unwrap();
        assert!(!zone.exists(), "the twin put the zone back");
        let err = plant.read_sensors_c().unwrap_err();
        assert!(err.to_string().contains("thermal_zone2/temp"), "{err}");
    }
}
