//! A fake sysfs tree in a temporary directory, for the tests of everything that writes the
//! managed cores' files: this crate's backend and safe state, and the launcher's fail-safe
//! (behind the `fake-sysfs` feature, so another crate's tests can use it).
//!
//! Tests run as root, so "not writable" is made real by mode bits the writers check, or by a
//! directory in place of a file, never by relying on the kernel refusing root.

use std::fs;
use std::os::unix::fs::PermissionsExt;
use std::path::{Path, PathBuf};

use super::SysfsConfig;

/// The operating points every fake CPU offers, kHz: 1.0–2.0 GHz in 100 MHz steps.
pub const FAKE_FREQS_KHZ: [u32; 11] = [
    1_000_000, 1_100_000, 1_200_000, 1_300_000, 1_400_000, 1_500_000, 1_600_000, 1_700_000,
    1_800_000, 1_900_000, 2_000_000,
];

/// A fake `sys/` tree; removed when dropped.
#[derive(Debug)]
pub struct FakeSysfs {
    dir: tempfile::TempDir,
}

impl Default for FakeSysfs {
    fn default() -> Self {
        FakeSysfs::new()
    }
}

impl FakeSysfs {
    /// 16 CPUs, online, each its own policy with the full table ([`FAKE_FREQS_KHZ`],
    /// `cpuinfo_min_freq`/`cpuinfo_max_freq` at its ends) and its cap at the top; two thermal
    /// zones at 45.5 and 51 °C; no kernel online mask.
    pub fn new() -> FakeSysfs {
        let fake = FakeSysfs {
            dir: tempfile::tempdir().unwrap_or_else(|e| panic!("temporary directory: {e}")),
        };
        let list = FAKE_FREQS_KHZ.map(|f| f.to_string()).join(" ");
        for cpu in 0..16 {
            fake.put(&format!("sys/devices/system/cpu/cpu{cpu}/online"), "1\n");
            let freq = format!("sys/devices/system/cpu/cpu{cpu}/cpufreq");
            fake.put(&format!("{freq}/scaling_max_freq"), "2000000\n");
            fake.put(
                &format!("{freq}/scaling_available_frequencies"),
                &format!("{list} \n"),
            );
            fake.put(&format!("{freq}/cpuinfo_min_freq"), "1000000\n");
            fake.put(&format!("{freq}/cpuinfo_max_freq"), "2000000\n");
            fake.put(&format!("{freq}/related_cpus"), &format!("{cpu}\n"));
        }
        fake.put("sys/class/thermal/thermal_zone0/temp", "45500\n");
        fake.put("sys/class/thermal/thermal_zone1/temp", "51000\n");
        fake
    }

    /// The root the `sys/` tree is under.
    pub fn root(&self) -> &Path {
        self.dir.path()
    }

    /// `rel` under the root.
    pub fn path(&self, rel: &str) -> PathBuf {
        self.dir.path().join(rel)
    }

    /// `rel` under `sys/devices/system/cpu/cpu<cpu>/`.
    pub fn cpu_path(&self, cpu: usize, rel: &str) -> PathBuf {
        self.path(&format!("sys/devices/system/cpu/cpu{cpu}/{rel}"))
    }

    /// Writes `text` to `rel` under the root, creating its directories.
    pub fn put(&self, rel: &str, text: &str) {
        let p = self.path(rel);
        if let Some(parent) = p.parent() {
            fs::create_dir_all(parent).unwrap_or_else(|e| panic!("{}: {e}", parent.display()));
        }
        fs::write(&p, text).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }

    /// The trimmed content of `rel` under the root.
    pub fn get(&self, rel: &str) -> String {
        let p = self.path(rel);
        fs::read_to_string(&p)
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
            .trim()
            .to_string()
    }

    /// The trimmed content of `file` of CPU `cpu` (`online`, `cpufreq/scaling_max_freq`, …).
    pub fn cpu(&self, cpu: usize, file: &str) -> String {
        self.get(&format!("sys/devices/system/cpu/cpu{cpu}/{file}"))
    }

    /// Removes `file` of CPU `cpu`.
    pub fn remove_cpu_file(&self, cpu: usize, file: &str) {
        let p = self.cpu_path(cpu, file);
        fs::remove_file(&p).unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }

    /// Clears the write bits of `file` of CPU `cpu` (the writers refuse it, even as root).
    pub fn make_read_only(&self, cpu: usize, file: &str) {
        let p = self.cpu_path(cpu, file);
        fs::set_permissions(&p, fs::Permissions::from_mode(0o444))
            .unwrap_or_else(|e| panic!("{}: {e}", p.display()));
    }

    /// CPUs `cpus` share one cpufreq policy (each one's `related_cpus` lists them all).
    pub fn share_policy(&self, cpus: &[usize]) {
        let list = cpus
            .iter()
            .map(ToString::to_string)
            .collect::<Vec<_>>()
            .join(" ");
        for &cpu in cpus {
            self.put(
                &format!("sys/devices/system/cpu/cpu{cpu}/cpufreq/related_cpus"),
                &format!("{list}\n"),
            );
        }
    }

    /// The default backend configuration (CPUs 1–15 managed) rooted at this tree.
    pub fn config(&self) -> SysfsConfig {
        SysfsConfig {
            root: self.dir.path().to_path_buf(),
            ..SysfsConfig::default()
        }
    }

    /// Each of `cpus` online with its frequency cap at `khz`.
    pub fn assert_online_at(&self, cpus: impl IntoIterator<Item = usize>, khz: u32) {
        for cpu in cpus {
            assert_eq!(self.cpu(cpu, "online"), "1", "cpu{cpu} online");
            assert_eq!(
                self.cpu(cpu, "cpufreq/scaling_max_freq"),
                khz.to_string(),
                "cpu{cpu} capped at {khz} kHz"
            );
        }
    }

    /// Managed CPUs 1–15 online at the lowest frequency, except those listed as offline; core 0
    /// untouched at the top.
    pub fn assert_safe(&self, offline: &[usize]) {
        for cpu in 1..16 {
            if offline.contains(&cpu) {
                assert_eq!(self.cpu(cpu, "online"), "0", "cpu{cpu} should be offline");
            } else {
                assert_eq!(self.cpu(cpu, "online"), "1", "cpu{cpu} online");
                assert_eq!(
                    self.cpu(cpu, "cpufreq/scaling_max_freq"),
                    "1000000",
                    "cpu{cpu} at min"
                );
            }
        }
        assert_eq!(
            self.cpu(0, "cpufreq/scaling_max_freq"),
            "2000000",
            "core 0 untouched"
        );
    }
}
