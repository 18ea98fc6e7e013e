//! `SysfsPlant` against a fake sysfs tree in a temporary directory ([`super::fake`]).

use std::fs;
use std::os::unix::fs::PermissionsExt;

use super::fake::{FAKE_FREQS_KHZ as FREQS, FakeSysfs as Fake};
use super::*;

fn setting(online: bool, opp_index: usize) -> CoreSetting {
    CoreSetting { online, opp_index }
}

#[test]
fn opens_in_the_safe_state_and_applies_settings() {
    let fake = Fake::new();
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    fake.assert_safe(&[]);
    assert_eq!(plant.num_managed_cores(), 15);
    assert_eq!(plant.opp_table_khz(), &FREQS);
    assert_eq!(plant.read_sensors_c().unwrap(), vec![45.5, 51.0]);
    let mut s = vec![setting(true, 10); 15];
    s[2] = setting(false, 4); // cpu3
    s[6] = setting(true, 3); // cpu7
    plant.apply(&s).unwrap();
    assert_eq!(fake.cpu(3, "online"), "0");
    assert_eq!(fake.cpu(7, "cpufreq/scaling_max_freq"), "1300000");
    assert_eq!(fake.cpu(15, "cpufreq/scaling_max_freq"), "2000000");
    assert_eq!(plant.settings(), &s[..]);
    plant.apply(&vec![setting(true, 0); 15]).unwrap();
    assert_eq!(fake.cpu(3, "online"), "1");
    fake.assert_safe(&[]);
    plant.step().unwrap();
}

/// `probe` (for `--check-config`) finds the machine as `open` does but writes nothing: the caps
/// stay at the top and an offline core offline, where `open` puts every core in the safe state.
#[test]
fn probe_finds_the_shape_and_writes_nothing() {
    let fake = Fake::new();
    fake.put("sys/devices/system/cpu/cpu4/online", "0");
    let plant = SysfsPlant::probe(fake.config()).unwrap();
    assert_eq!(plant.num_managed_cores(), 15);
    assert_eq!(plant.num_sensors(), 2);
    assert_eq!(plant.opp_table_khz(), &FREQS);
    assert_eq!(fake.cpu(4, "online"), "0");
    fake.assert_online_at((1..16).filter(|&c| c != 4), 2_000_000);
    drop(plant);
    // The contrast: opening writes the safe state.
    let _plant = SysfsPlant::open(fake.config()).unwrap();
    fake.assert_safe(&[]);
}

#[test]
fn missing_thermal_zone_is_an_error_with_its_path_and_leaves_the_safe_state() {
    let fake = Fake::new();
    let cfg = SysfsConfig {
        thermal_zones: vec![0, 3],
        ..fake.config()
    };
    let err = SysfsPlant::open(cfg).unwrap_err();
    assert!(
        matches!(&err, SysfsError::MissingFile { path } if path.ends_with("thermal_zone3/temp")),
        "{err}"
    );
    assert!(err.to_string().contains("thermal_zone3/temp"));
    fake.assert_safe(&[]);
}

#[test]
fn no_thermal_zone_at_all_is_an_error() {
    let fake = Fake::new();
    fs::remove_dir_all(fake.path("sys/class/thermal/thermal_zone0")).unwrap();
    fs::remove_dir_all(fake.path("sys/class/thermal/thermal_zone1")).unwrap();
    let err = SysfsPlant::open(fake.config()).unwrap_err();
    assert!(matches!(err, SysfsError::NoThermalZones { .. }), "{err}");
}

#[test]
fn read_only_file_is_an_error_with_its_path_and_the_core_goes_offline_instead() {
    let fake = Fake::new();
    let rel = "sys/devices/system/cpu/cpu5/cpufreq/scaling_max_freq";
    fs::set_permissions(fake.path(rel), fs::Permissions::from_mode(0o444)).unwrap();
    let err = SysfsPlant::open(fake.config()).unwrap_err();
    assert!(
        matches!(&err, SysfsError::NotWritable { path, .. } if path == &fake.path(rel)),
        "{err}"
    );
    assert!(err.to_string().contains(rel), "{err}");
    // The cap could not be written, so the safe state for cpu5 is offline.
    fake.assert_safe(&[5]);
    assert_eq!(
        fake.cpu(5, "cpufreq/scaling_max_freq"),
        "2000000",
        "the read-only file was not written"
    );
}

#[test]
fn file_replaced_by_a_directory_is_not_writable() {
    let fake = Fake::new();
    let rel = "sys/devices/system/cpu/cpu9/online";
    fs::remove_file(fake.path(rel)).unwrap();
    fs::create_dir(fake.path(rel)).unwrap();
    let err = SysfsPlant::open(fake.config()).unwrap_err();
    assert!(
        matches!(&err, SysfsError::NotWritable { path, .. } if path.ends_with("cpu9/online")),
        "{err}"
    );
    // cpu9 cannot be hotplugged, but its cap can be written: it is capped.
    assert_eq!(fake.cpu(9, "cpufreq/scaling_max_freq"), "1000000");
    fake.assert_online_at((1..16).filter(|&c| c != 9), 1_000_000);
}

#[test]
fn file_made_read_only_after_open_fails_apply_and_leaves_the_safe_state() {
    let fake = Fake::new();
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    plant.apply(&vec![setting(true, 10); 15]).unwrap();
    let rel = "sys/devices/system/cpu/cpu12/cpufreq/scaling_max_freq";
    fs::set_permissions(fake.path(rel), fs::Permissions::from_mode(0o444)).unwrap();
    let err = plant.apply(&vec![setting(true, 5); 15]).unwrap_err();
    assert!(err.to_string().contains(rel), "{err}");
    // cpu12 is stuck at its last cap, so the safe state takes it offline.
    fake.assert_safe(&[12]);
    assert!(!plant.settings()[11].online);
    assert!(
        plant
            .settings()
            .iter()
            .enumerate()
            .all(|(i, s)| i == 11 || *s == CoreSetting::SAFE)
    );
}

#[test]
fn core_that_refuses_to_go_offline_is_an_error_with_its_path_and_leaves_the_safe_state() {
    let fake = Fake::new();
    // The kernel's online mask says every CPU stays online, whatever is written.
    fake.put("sys/devices/system/cpu/online", "0-15\n");
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    let mut s = vec![setting(true, 8); 15];
    s[3] = setting(false, 0); // cpu4
    let err = plant.apply(&s).unwrap_err();
    assert!(
        matches!(&err, PlantError::Sysfs(SysfsError::HotplugRefused { path, wanted_online: false }) if path.ends_with("cpu4/online")),
        "{err}"
    );
    assert!(err.to_string().contains("cpu4/online") && err.to_string().contains("refused"));
    fake.assert_safe(&[]);
    assert!(plant.settings().iter().all(|s| *s == CoreSetting::SAFE));
}

#[test]
fn frequency_not_in_the_table_is_an_error_with_its_path_and_leaves_the_safe_state() {
    let fake = Fake::new();
    let rel = "sys/devices/system/cpu/cpu7/cpufreq/scaling_available_frequencies";
    fake.put(
        rel,
        "1000000 1100000 1200000 1400000 1500000 1600000 1700000 1800000 1900000 2000000\n",
    );
    let cfg = SysfsConfig {
        opp_khz: FREQS.to_vec(),
        ..fake.config()
    };
    let err = SysfsPlant::open(cfg).unwrap_err();
    assert!(
        matches!(&err, SysfsError::FrequencyNotInTable { path, freq_khz: 1_300_000 } if path == &fake.path(rel)),
        "{err}"
    );
    assert!(err.to_string().contains(rel) && err.to_string().contains("1300000"));
    fake.assert_safe(&[]);
}

#[test]
fn cap_file_turned_into_a_device_symlink_fails_apply_and_the_core_goes_offline() {
    let fake = Fake::new();
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    let rel = "sys/devices/system/cpu/cpu2/cpufreq/scaling_max_freq";
    fs::remove_file(fake.path(rel)).unwrap();
    std::os::unix::fs::symlink("/dev/null", fake.path(rel)).unwrap();
    let err = plant.apply(&vec![setting(true, 6); 15]).unwrap_err();
    assert!(
        matches!(&err, PlantError::Sysfs(SysfsError::NotWritable { path, .. }) if path.ends_with("cpu2/cpufreq/scaling_max_freq")),
        "{err}"
    );
    assert!(
        !plant.settings()[1].online,
        "cpu2 cannot be capped, so it is offline"
    );
    assert_eq!(fake.cpu(2, "online"), "0");
}

#[test]
fn shared_policy_with_core_0_is_held_at_the_top() {
    let fake = Fake::new();
    fake.put("sys/devices/system/cpu/cpu0/cpufreq/related_cpus", "0 1\n");
    fake.put("sys/devices/system/cpu/cpu1/cpufreq/related_cpus", "0 1\n");
    fake.put("sys/devices/system/cpu/cpu2/cpufreq/related_cpus", "2 3\n");
    fake.put("sys/devices/system/cpu/cpu3/cpufreq/related_cpus", "2 3\n");
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    // Even the safe state does not throttle core 0's policy.
    assert_eq!(fake.cpu(1, "cpufreq/scaling_max_freq"), "2000000");
    let mut s = vec![setting(true, 0); 15];
    s[2] = setting(true, 7); // cpu3 raises its policy (cpu2, cpu3)
    plant.apply(&s).unwrap();
    assert_eq!(fake.cpu(2, "cpufreq/scaling_max_freq"), "1700000");
    assert_eq!(fake.cpu(3, "cpufreq/scaling_max_freq"), "1700000");
    assert_eq!(fake.cpu(4, "cpufreq/scaling_max_freq"), "1000000");
}

#[test]
fn bad_sensor_content_is_a_parse_error_with_its_path() {
    let fake = Fake::new();
    let plant = SysfsPlant::open(fake.config()).unwrap();
    fake.put("sys/class/thermal/thermal_zone1/temp", "hot\n");
    let err = plant.read_sensors_c().unwrap_err();
    assert!(
        err.to_string().contains("thermal_zone1/temp") && err.to_string().contains("hot"),
        "{err}"
    );
}

#[test]
fn cpulists_parse_both_kernel_formats() {
    let p = Path::new("x");
    assert_eq!(
        parse_cpulist(p, "0-3,8,10-11\n").unwrap(),
        BTreeSet::from([0, 1, 2, 3, 8, 10, 11])
    );
    assert_eq!(
        parse_cpulist(p, "4 5 6 7\n").unwrap(),
        BTreeSet::from([4, 5, 6, 7])
    );
    assert!(parse_cpulist(p, "3-1").is_err());
    assert!(parse_cpulist(p, "a").is_err());
}

// The plant's guard path: `enter_safe_state` after the controller has moved the cores.

#[test]
fn guard_safe_state_keeps_a_policy_shared_with_core_0_at_the_top_and_caps_the_others() {
    let fake = Fake::new();
    fake.share_policy(&[0, 1]);
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    let mut s = vec![setting(true, 9); 15];
    s[4] = setting(false, 9); // cpu5
    plant.apply(&s).unwrap();
    plant.enter_safe_state().unwrap();
    fake.assert_online_at([1], 2_000_000);
    fake.assert_online_at(2..16, 1_000_000);
    assert!(plant.settings().iter().all(|s| *s == CoreSetting::SAFE));
}

#[test]
fn guard_safe_state_takes_a_core_whose_cap_is_read_only_offline_and_reports_the_file() {
    let fake = Fake::new();
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    plant.apply(&vec![setting(true, 10); 15]).unwrap();
    let rel = "sys/devices/system/cpu/cpu6/cpufreq/scaling_max_freq";
    fs::set_permissions(fake.path(rel), fs::Permissions::from_mode(0o444)).unwrap();
    let err = plant.enter_safe_state().unwrap_err();
    assert!(
        matches!(&err, PlantError::Sysfs(SysfsError::NotWritable { path, .. }) if path == &fake.path(rel)),
        "{err}"
    );
    fake.assert_safe(&[6]);
    assert!(!plant.settings()[5].online);
    // Once the file is writable again, the next apply brings cpu6 back online and caps it.
    fs::set_permissions(fake.path(rel), fs::Permissions::from_mode(0o644)).unwrap();
    plant.apply(&vec![setting(true, 2); 15]).unwrap();
    fake.assert_online_at([6], 1_200_000);
}

#[test]
fn guard_safe_state_needs_no_frequency_list_the_plant_has_its_table() {
    let fake = Fake::new();
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    plant.apply(&vec![setting(true, 10); 15]).unwrap();
    // The list (and cpuinfo_min_freq) disappear after open: the plant's own table still gives
    // the lowest operating point.
    fake.remove_cpu_file(4, "cpufreq/scaling_available_frequencies");
    fake.put(
        "sys/devices/system/cpu/cpu4/cpufreq/cpuinfo_min_freq",
        "600000\n",
    );
    plant.enter_safe_state().unwrap();
    fake.assert_safe(&[]);
}

#[test]
fn guard_safe_state_tries_every_core_and_returns_the_first_error() {
    let fake = Fake::new();
    let mut plant = SysfsPlant::open(fake.config()).unwrap();
    plant.apply(&vec![setting(true, 10); 15]).unwrap();
    for cpu in [3, 11] {
        let rel = format!("sys/devices/system/cpu/cpu{cpu}/cpufreq/scaling_max_freq");
        fs::set_permissions(fake.path(&rel), fs::Permissions::from_mode(0o444)).unwrap();
    }
    let err = plant.enter_safe_state().unwrap_err();
    assert!(
        err.to_string().contains("cpu3/cpufreq/scaling_max_freq"),
        "{err}"
    );
    fake.assert_safe(&[3, 11]);
}

// The open-failure path: `open` fails, and the safe state is written from the configuration
// (a cap that cannot be written: `read_only_file_is_an_error_with_its_path_and_the_core_goes_offline_instead`).

#[test]
fn failed_open_keeps_a_policy_shared_with_core_0_at_the_top_and_caps_the_others() {
    let fake = Fake::new();
    fake.share_policy(&[0, 1]);
    fake.share_policy(&[2, 3]);
    fs::remove_dir_all(fake.path("sys/class/thermal/thermal_zone1")).unwrap();
    let cfg = SysfsConfig {
        thermal_zones: vec![0, 1],
        ..fake.config()
    };
    let err = SysfsPlant::open(cfg).unwrap_err();
    assert!(matches!(err, SysfsError::MissingFile { .. }), "{err}");
    assert_eq!(fake.cpu(1, "cpufreq/scaling_max_freq"), "2000000");
    fake.assert_online_at(2..16, 1_000_000);
}

#[test]
fn failed_open_without_a_frequency_list_caps_at_cpuinfo_min_freq() {
    let fake = Fake::new();
    fake.remove_cpu_file(4, "cpufreq/scaling_available_frequencies");
    fake.put(
        "sys/devices/system/cpu/cpu4/cpufreq/cpuinfo_min_freq",
        "600000\n",
    );
    let err = SysfsPlant::open(fake.config()).unwrap_err();
    assert!(
        matches!(&err, SysfsError::MissingFile { path } if path.ends_with("cpu4/cpufreq/scaling_available_frequencies")),
        "{err}"
    );
    fake.assert_online_at([4], 600_000);
    fake.assert_online_at((1..16).filter(|&c| c != 4), 1_000_000);
}

#[test]
fn failed_open_with_a_configured_table_caps_at_its_lowest() {
    let fake = Fake::new();
    fs::remove_dir_all(fake.path("sys/class/thermal/thermal_zone0")).unwrap();
    let cfg = SysfsConfig {
        opp_khz: vec![1_400_000, 1_200_000, 2_000_000],
        thermal_zones: vec![0],
        ..fake.config()
    };
    SysfsPlant::open(cfg).unwrap_err();
    fake.assert_online_at(1..16, 1_200_000);
}
