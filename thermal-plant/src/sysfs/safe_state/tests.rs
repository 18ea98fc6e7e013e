//! [`write_safe_state`] on a fake sysfs tree ([`super::super::fake`]).

use super::super::fake::FakeSysfs;
use super::*;

const MANAGED: [usize; 15] = [1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15];

/// Every managed CPU starts offline at the top, so the safe state has something to do.
fn fake() -> FakeSysfs {
    let fake = FakeSysfs::new();
    for cpu in MANAGED {
        fake.put(&format!("sys/devices/system/cpu/cpu{cpu}/online"), "0\n");
    }
    fake
}

fn set_of(report: &SafeStateReport, cpu: usize) -> SafeSetting {
    report
        .cpus
        .iter()
        .find(|c| c.cpu == cpu)
        .map(|c| c.set)
        .unwrap_or_else(|| panic!("cpu{cpu} not in the report: {report:?}"))
}

#[test]
fn every_managed_cpu_goes_online_at_its_lowest_frequency() {
    let fake = fake();
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    assert!(report.all_safe());
    assert_eq!(report.cpus.len(), 15);
    assert!(
        report
            .cpus
            .iter()
            .zip(MANAGED)
            .all(|(c, n)| c.cpu == n && c.set == SafeSetting::Capped { khz: 1_000_000 })
    );
    fake.assert_safe(&[]);
    assert_eq!(fake.cpu(0, "online"), "1");
}

#[test]
fn a_configured_table_gives_the_lowest_and_the_top() {
    let fake = fake();
    fake.share_policy(&[0, 1]);
    let table = [1_500_000, 1_200_000, 1_800_000];
    let report = write_safe_state(fake.root(), &MANAGED, &table);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    assert_eq!(set_of(&report, 2), SafeSetting::Capped { khz: 1_200_000 });
    assert_eq!(fake.cpu(2, "cpufreq/scaling_max_freq"), "1200000");
    assert_eq!(
        set_of(&report, 1),
        SafeSetting::KeptAtTop {
            khz: 1_800_000,
            shared_with: 0
        }
    );
    assert_eq!(fake.cpu(1, "cpufreq/scaling_max_freq"), "1800000");
}

#[test]
fn a_cpu_sharing_a_policy_with_an_unmanaged_cpu_stays_at_the_top() {
    let fake = fake();
    fake.put(
        "sys/devices/system/cpu/cpu1/cpufreq/scaling_max_freq",
        "1500000\n",
    );
    fake.share_policy(&[0, 1]);
    fake.share_policy(&[2, 3]);
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    let top = SafeSetting::KeptAtTop {
        khz: 2_000_000,
        shared_with: 0,
    };
    assert_eq!(set_of(&report, 1), top);
    assert_eq!(
        top.to_string(),
        "kept at the top, 2000000 kHz, because it shares a cpufreq policy with unmanaged CPU 0"
    );
    fake.assert_online_at([1], 2_000_000);
    // A policy of managed CPUs only is capped.
    for cpu in 2..16 {
        assert_eq!(set_of(&report, cpu), SafeSetting::Capped { khz: 1_000_000 });
        assert_eq!(fake.cpu(cpu, "cpufreq/scaling_max_freq"), "1000000");
    }
    // Not managed: untouched.
    assert_eq!(fake.cpu(0, "cpufreq/scaling_max_freq"), "2000000");
}

#[test]
fn a_cap_that_cannot_be_written_takes_the_cpu_offline() {
    let fake = fake();
    fake.make_read_only(5, "cpufreq/scaling_max_freq");
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert_eq!(set_of(&report, 5), SafeSetting::Offline);
    assert!(report.all_safe());
    fake.assert_safe(&[5]);
    assert_eq!(fake.cpu(5, "cpufreq/scaling_max_freq"), "2000000");
    assert_eq!(report.errors.len(), 1, "{:?}", report.errors);
    let e = &report.errors[0];
    assert_eq!(e.cpu, 5);
    assert!(
        matches!(&e.error, SysfsError::NotWritable { path, .. } if path == &fake.cpu_path(5, "cpufreq/scaling_max_freq"))
    );
    let text = e.to_string();
    assert!(
        text.starts_with("cpu5: ")
            && text.contains("cpu5/cpufreq/scaling_max_freq")
            && text.contains("taken offline instead"),
        "{text}"
    );
}

#[test]
fn without_available_frequencies_cpuinfo_min_and_max_freq_are_used() {
    let fake = fake();
    fake.share_policy(&[0, 1]);
    for cpu in [1, 2] {
        fake.remove_cpu_file(cpu, "cpufreq/scaling_available_frequencies");
        fake.put(
            &format!("sys/devices/system/cpu/cpu{cpu}/cpufreq/cpuinfo_min_freq"),
            "600000\n",
        );
        fake.put(
            &format!("sys/devices/system/cpu/cpu{cpu}/cpufreq/cpuinfo_max_freq"),
            "2400000\n",
        );
    }
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    assert_eq!(set_of(&report, 2), SafeSetting::Capped { khz: 600_000 });
    assert_eq!(fake.cpu(2, "cpufreq/scaling_max_freq"), "600000");
    assert_eq!(
        set_of(&report, 1),
        SafeSetting::KeptAtTop {
            khz: 2_400_000,
            shared_with: 0
        }
    );
    assert_eq!(set_of(&report, 3), SafeSetting::Capped { khz: 1_000_000 });
}

#[test]
fn without_any_frequency_the_cpu_goes_offline() {
    let fake = fake();
    fake.remove_cpu_file(4, "cpufreq/scaling_available_frequencies");
    fake.remove_cpu_file(4, "cpufreq/cpuinfo_min_freq");
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert_eq!(set_of(&report, 4), SafeSetting::Offline);
    fake.assert_safe(&[4]);
    assert_eq!(report.errors.len(), 1, "{:?}", report.errors);
    assert!(
        report.errors[0]
            .to_string()
            .contains("cpu4/cpufreq/cpuinfo_min_freq"),
        "{}",
        report.errors[0]
    );
}

#[test]
fn an_empty_frequency_list_is_an_error_not_a_fallback() {
    let fake = fake();
    fake.put(
        "sys/devices/system/cpu/cpu4/cpufreq/scaling_available_frequencies",
        "\n",
    );
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert_eq!(set_of(&report, 4), SafeSetting::Offline);
    assert!(
        matches!(&report.errors[0].error, SysfsError::Parse { path, .. } if path.ends_with("cpu4/cpufreq/scaling_available_frequencies"))
    );
}

#[test]
fn every_cpu_is_attempted_and_every_error_names_its_file_and_what_to_do() {
    let fake = fake();
    // cpu17 does not exist; cpu3's hotplug file is read-only (it stays offline, but is capped);
    // cpu9 can be neither capped nor taken offline.
    fake.make_read_only(3, "online");
    fake.put("sys/devices/system/cpu/cpu9/online", "1\n");
    fake.make_read_only(9, "online");
    fake.make_read_only(9, "cpufreq/scaling_max_freq");
    let cpus = [1, 17, 3, 9, 15];
    let report = write_safe_state(fake.root(), &cpus, &[]);
    let sets: Vec<SafeSetting> = report.cpus.iter().map(|c| c.set).collect();
    let capped = SafeSetting::Capped { khz: 1_000_000 };
    assert_eq!(
        sets,
        [
            capped,
            SafeSetting::NotSafe,
            capped,
            SafeSetting::NotSafe,
            capped
        ]
    );
    assert!(!report.all_safe());
    assert_eq!(fake.cpu(3, "online"), "0");
    assert_eq!(fake.cpu(3, "cpufreq/scaling_max_freq"), "1000000");
    assert_eq!(fake.cpu(15, "cpufreq/scaling_max_freq"), "1000000");
    let texts: Vec<String> = report.errors.iter().map(ToString::to_string).collect();
    let cpus_of: Vec<usize> = report.errors.iter().map(|e| e.cpu).collect();
    // cpu9: online (read-only), cap (read-only), offline (read-only).
    assert_eq!(cpus_of, [17, 3, 9, 9, 9], "{texts:#?}");
    assert!(texts[0].contains("cpu17") && texts[0].contains("remove it from the managed CPUs"));
    assert!(texts[1].contains("cpu3/online") && texts[1].contains("may stay offline"));
    assert!(
        texts[3].contains("cpu9/cpufreq/scaling_max_freq")
            && texts[3].contains("cannot be taken offline instead")
    );
    assert!(
        texts[4].contains("cpu9/online")
            && texts[4].contains("neither capped nor offline")
            && texts[4].contains("cap it by hand"),
        "{}",
        texts[4]
    );
}

#[test]
fn a_cpu_that_refuses_to_go_offline_is_not_safe() {
    let fake = fake();
    // The kernel's online mask says every CPU stays online, whatever is written.
    fake.put("sys/devices/system/cpu/online", "0-15\n");
    fake.make_read_only(7, "cpufreq/scaling_max_freq");
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert_eq!(set_of(&report, 7), SafeSetting::NotSafe);
    assert!(matches!(
        &report.errors[1].error,
        SysfsError::HotplugRefused { path, wanted_online: false } if path.ends_with("cpu7/online")
    ));
    assert_eq!(set_of(&report, 8), SafeSetting::Capped { khz: 1_000_000 });
}

#[test]
fn a_cpu_the_kernel_cannot_hotplug_is_capped() {
    let fake = fake();
    fake.remove_cpu_file(2, "online");
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert!(report.errors.is_empty(), "{:?}", report.errors);
    assert_eq!(set_of(&report, 2), SafeSetting::Capped { khz: 1_000_000 });
    assert_eq!(fake.cpu(2, "cpufreq/scaling_max_freq"), "1000000");
}

#[test]
fn an_unreadable_policy_is_capped_at_the_lowest_and_said_so() {
    let fake = fake();
    fake.put(
        "sys/devices/system/cpu/cpu1/cpufreq/related_cpus",
        "zero one\n",
    );
    let report = write_safe_state(fake.root(), &MANAGED, &[]);
    assert_eq!(set_of(&report, 1), SafeSetting::Capped { khz: 1_000_000 });
    assert_eq!(report.errors.len(), 1);
    let text = report.errors[0].to_string();
    assert!(
        text.contains("cpu1/cpufreq/related_cpus") && text.contains("capped at the lowest anyway"),
        "{text}"
    );
}
