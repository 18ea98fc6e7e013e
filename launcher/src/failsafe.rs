//! The fail-safe state of the managed cores, written by the launcher when the controller dies on
//! real hardware and before it is restarted (ARCHITECTURE.md, invariant 5): every managed CPU
//! online (so no load piles up on fewer cores) at its lowest available frequency
//! (`scaling_max_freq` = the smallest of `scaling_available_frequencies`, or `cpuinfo_min_freq`
//! where the driver lists none). The same state the controller's own guard uses.
//!
//! Paths are under a configurable root (`<root>/sys/devices/system/cpu/cpuN/…`), so tests run it
//! against a fake tree. Every CPU is attempted even when one fails; the errors are returned
//! together.

use std::path::{Path, PathBuf};

/// One file that could not be read, parsed or written.
#[derive(Debug, thiserror::Error)]
pub enum FailsafeError {
    /// A file is missing or unreadable.
    #[error("cannot read {path}: {source}")]
    Read {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// A file holds no frequency.
    #[error("{path} holds no frequency in kHz: {text:?}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Its content.
        text: String,
    },
    /// A file cannot be written (the launcher needs root or write access to sysfs).
    #[error("cannot write {value:?} to {path}: {source}")]
    Write {
        /// The file.
        path: PathBuf,
        /// What was written.
        value: String,
        /// Cause.
        source: std::io::Error,
    },
}

/// What was set on one CPU.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SafeCpu {
    /// The CPU.
    pub cpu: usize,
    /// The frequency limit written, kHz.
    pub freq_khz: u64,
}

/// `<root>/sys/devices/system/cpu/cpu<cpu>`.
pub fn cpu_dir(root: &Path, cpu: usize) -> PathBuf {
    root.join("sys/devices/system/cpu")
        .join(format!("cpu{cpu}"))
}

/// Puts every CPU of `cpus` online at its lowest frequency. Returns what was set, and every
/// error met on the way (empty on success).
pub fn apply(root: &Path, cpus: &[usize]) -> (Vec<SafeCpu>, Vec<FailsafeError>) {
    let mut done = Vec::new();
    let mut errors = Vec::new();
    for &cpu in cpus {
        match apply_one(root, cpu) {
            Ok(s) => done.push(s),
            Err(e) => errors.push(e),
        }
    }
    (done, errors)
}

fn apply_one(root: &Path, cpu: usize) -> Result<SafeCpu, FailsafeError> {
    let dir = cpu_dir(root, cpu);
    // Online first: an offline CPU may have no cpufreq directory. Some CPUs (often cpu0)
    // cannot be taken offline and have no `online` file: nothing to do for those.
    let online = dir.join("online");
    if online.exists() {
        write(&online, "1")?;
    }
    let freq = dir.join("cpufreq");
    let available = freq.join("scaling_available_frequencies");
    let lowest = if available.exists() {
        let text = read(&available)?;
        text.split_whitespace()
            .filter_map(|t| t.parse::<u64>().ok())
            .min()
            .ok_or(FailsafeError::Parse {
                path: available,
                text,
            })?
    } else {
        let path = freq.join("cpuinfo_min_freq");
        let text = read(&path)?;
        text.trim()
            .parse::<u64>()
            .map_err(|_| FailsafeError::Parse { path, text })?
    };
    write(&freq.join("scaling_max_freq"), &lowest.to_string())?;
    Ok(SafeCpu {
        cpu,
        freq_khz: lowest,
    })
}

fn read(path: &Path) -> Result<String, FailsafeError> {
    std::fs::read_to_string(path).map_err(|source| FailsafeError::Read {
        path: path.to_path_buf(),
        source,
    })
}

fn write(path: &Path, value: &str) -> Result<(), FailsafeError> {
    // sysfs attributes are written in place, never created: a missing file is an error.
    std::fs::OpenOptions::new()
        .write(true)
        .truncate(true)
        .open(path)
        .and_then(|mut f| std::io::Write::write_all(&mut f, value.as_bytes()))
        .map_err(|source| FailsafeError::Write {
            path: path.to_path_buf(),
            value: value.to_owned(),
            source,
        })
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, clippy::expect_used)]
    use super::*;

    fn put(root: &Path, rel: &str, text: &str) {
        let p = root.join(rel);
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(p, text).unwrap();
    }

    fn get(root: &Path, cpu: usize, rel: &str) -> String {
        std::fs::read_to_string(cpu_dir(root, cpu).join(rel))
            .unwrap()
            .trim()
            .to_owned()
    }

    fn fake_tree(cpus: usize) -> tempfile::TempDir {
        let dir = tempfile::tempdir().unwrap();
        for cpu in 0..cpus {
            let base = format!("sys/devices/system/cpu/cpu{cpu}");
            if cpu > 0 {
                put(dir.path(), &format!("{base}/online"), "0\n");
            }
            put(
                dir.path(),
                &format!("{base}/cpufreq/scaling_max_freq"),
                "2000000\n",
            );
            put(
                dir.path(),
                &format!("{base}/cpufreq/scaling_available_frequencies"),
                "2000000 1500000 1000000 \n",
            );
        }
        dir
    }

    #[test]
    fn managed_cpus_go_online_at_their_lowest_frequency() {
        let t = fake_tree(4);
        let (done, errors) = apply(t.path(), &[1, 2, 3]);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(done.len(), 3);
        for cpu in 1..4 {
            assert_eq!(get(t.path(), cpu, "online"), "1");
            assert_eq!(get(t.path(), cpu, "cpufreq/scaling_max_freq"), "1000000");
        }
        // Not managed: untouched.
        assert_eq!(get(t.path(), 0, "cpufreq/scaling_max_freq"), "2000000");
    }

    #[test]
    fn without_a_frequency_list_cpuinfo_min_freq_is_used() {
        let t = fake_tree(2);
        std::fs::remove_file(cpu_dir(t.path(), 1).join("cpufreq/scaling_available_frequencies"))
            .unwrap();
        put(
            t.path(),
            "sys/devices/system/cpu/cpu1/cpufreq/cpuinfo_min_freq",
            "600000\n",
        );
        let (done, errors) = apply(t.path(), &[1]);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(done[0].freq_khz, 600_000);
        assert_eq!(get(t.path(), 1, "cpufreq/scaling_max_freq"), "600000");
    }

    #[test]
    fn a_missing_cpu_is_reported_and_the_others_still_made_safe() {
        let t = fake_tree(3);
        let (done, errors) = apply(t.path(), &[1, 7, 2]);
        assert_eq!(done.len(), 2);
        assert_eq!(errors.len(), 1);
        assert!(errors[0].to_string().contains("cpu7"), "{}", errors[0]);
        assert_eq!(get(t.path(), 2, "cpufreq/scaling_max_freq"), "1000000");
    }
}
