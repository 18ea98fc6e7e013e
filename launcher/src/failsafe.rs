//! The fail-safe state of the managed cores, written by the launcher when the controller dies on
//! real hardware and before it is restarted (ARCHITECTURE.md, invariant 5). It is the plant's own
//! safe state, [`thermal_plant::sysfs::write_safe_state`], the code the controller's guard runs:
//! every managed CPU online at its lowest operating point, a CPU whose cpufreq policy also drives
//! an unmanaged CPU (ASTREA's core 0) at the top, and a CPU whose frequency cannot be capped
//! offline; every CPU is attempted even when one fails, and every error is returned.
//!
//! The launcher does not read the controller's operating-point table, so a CPU's lowest is its
//! own: the smallest of `scaling_available_frequencies`, or `cpuinfo_min_freq` where the driver
//! lists none. Paths are under a configurable root (`<root>/sys/devices/system/cpu/cpuN/…`), so
//! tests run it against a fake tree.

use std::path::Path;

pub use thermal_plant::sysfs::{SafeCpu, SafeSetting, SafeStateError};

/// Puts every CPU of `cpus` in the safe state. Returns what was set on each CPU, in order, and
/// every error met on the way (empty on success).
pub fn apply(root: &Path, cpus: &[usize]) -> (Vec<SafeCpu>, Vec<SafeStateError>) {
    let report = thermal_plant::sysfs::write_safe_state(root, cpus, &[]);
    (report.cpus, report.errors)
}

#[cfg(test)]
mod tests {
    use super::*;
    use thermal_plant::sysfs::fake::FakeSysfs;

    const MANAGED: [usize; 15] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15];

    /// The controller died with some managed CPUs offline and the rest at the top.
    fn after_the_controller_died() -> FakeSysfs {
        let fake = FakeSysfs::new();
        for cpu in [2, 7, 12] {
            fake.put(&format!("sys/devices/system/cpu/cpu{cpu}/online"), "0\n");
        }
        fake
    }

    #[test]
    fn managed_cpus_go_online_at_their_lowest_frequency() {
        let fake = after_the_controller_died();
        let (done, errors) = apply(fake.root(), &MANAGED);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(done.len(), 15);
        assert!(
            done.iter()
                .all(|c| c.set == SafeSetting::Capped { khz: 1_000_000 })
        );
        // Not managed: untouched.
        fake.assert_safe(&[]);
    }

    #[test]
    fn a_cpu_sharing_a_policy_with_core_0_stays_at_the_top() {
        let fake = after_the_controller_died();
        fake.share_policy(&[0, 1]);
        let (done, errors) = apply(fake.root(), &MANAGED);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(
            done[0].set,
            SafeSetting::KeptAtTop {
                khz: 2_000_000,
                shared_with: 0
            }
        );
        fake.assert_online_at([1], 2_000_000);
        fake.assert_online_at(2..16, 1_000_000);
    }

    #[test]
    fn a_cpu_whose_cap_cannot_be_written_goes_offline() {
        let fake = after_the_controller_died();
        fake.make_read_only(9, "cpufreq/scaling_max_freq");
        let (done, errors) = apply(fake.root(), &MANAGED);
        assert_eq!(done[8].set, SafeSetting::Offline);
        fake.assert_safe(&[9]);
        assert_eq!(errors.len(), 1, "{errors:?}");
        let text = errors[0].to_string();
        assert!(
            text.contains("cpu9/cpufreq/scaling_max_freq") && text.contains("taken offline"),
            "{text}"
        );
    }

    #[test]
    fn without_a_frequency_list_cpuinfo_min_freq_is_used() {
        let fake = after_the_controller_died();
        fake.remove_cpu_file(2, "cpufreq/scaling_available_frequencies");
        fake.put(
            "sys/devices/system/cpu/cpu2/cpufreq/cpuinfo_min_freq",
            "600000\n",
        );
        let (done, errors) = apply(fake.root(), &MANAGED);
        assert!(errors.is_empty(), "{errors:?}");
        assert_eq!(done[1].set, SafeSetting::Capped { khz: 600_000 });
        fake.assert_online_at([2], 600_000);
        assert_eq!(fake.cpu(3, "cpufreq/scaling_max_freq"), "1000000");
    }

    #[test]
    fn a_missing_cpu_is_reported_and_the_others_still_made_safe() {
        let fake = after_the_controller_died();
        let (done, errors) = apply(fake.root(), &[1, 17, 2]);
        let sets: Vec<SafeSetting> = done.iter().map(|c| c.set).collect();
        let capped = SafeSetting::Capped { khz: 1_000_000 };
        assert_eq!(sets, [capped, SafeSetting::NotSafe, capped]);
        assert_eq!(errors.len(), 1);
        assert!(errors[0].to_string().contains("cpu17"), "{}", errors[0]);
        assert_eq!(fake.cpu(2, "cpufreq/scaling_max_freq"), "1000000");
    }
}
