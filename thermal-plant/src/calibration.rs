//! Calibration tests: the plant's presets make the control problem real. These
//! pin physics, not a controller: the parameters come from the SoC and board, and these tests
//! only check the consequences. Figures quoted in `docs/plant.md` are printed with
//! `cargo test --release -p thermal-plant calibration -- --nocapture`.

use super::config::{Scenario, SimConfig};
use super::environment::EnvironmentConfig;
use super::sim::SimPlant;
use super::{CoreSetting, Plant, peak_c};

fn uniform(plant: &SimPlant, opp_index: usize) -> Vec<CoreSetting> {
    vec![
        CoreSetting {
            online: true,
            opp_index
        };
        plant.num_managed_cores()
    ]
}

/// Seconds of all-max until the first sensor reads ≥ limit, starting from the safe steady state
/// at mission time `start_s` of the profile; `None` if not within `max_s`.
fn all_max_time_to_violation_s(scenario: Scenario, start_s: f64, max_s: u64) -> Option<u64> {
    let mut cfg = SimConfig::preset(scenario);
    // Shift the profile so that mission time 0 is `start_s` of the preset's profile.
    match &mut cfg.environment {
        EnvironmentConfig::Ground {
            start_time_of_day_h,
            ..
        } => *start_time_of_day_h = (*start_time_of_day_h + start_s / 3600.0).rem_euclid(24.0),
        EnvironmentConfig::Iss {
            start_phase,
            orbit_period_s,
            ..
        } => *start_phase += start_s / *orbit_period_s,
        EnvironmentConfig::Constant { .. } => {}
    }
    let mut plant = SimPlant::new(cfg, 1).ok()?;
    let top = plant.opp_table_khz().len() - 1;
    plant.apply(&uniform(&plant, top)).ok()?;
    for s in 1..=max_s {
        plant.step().ok()?;
        if peak_c(&plant.read_sensors_c().ok()?) >= plant.limit_c() {
            return Some(s);
        }
    }
    None
}

#[test]
fn all_max_violates_within_minutes_in_both_scenarios() {
    // Ground: at the start of the working day (08:00) and mid-night (01:00, warmest air).
    // ISS: at sunrise, mid-sun, sunset and mid-eclipse.
    let cases = [
        (Scenario::Ground, 0.0, "ground 08:00"),
        (Scenario::Ground, 17.0 * 3600.0, "ground 01:00"),
        (Scenario::Iss, 0.0, "iss sunrise"),
        (Scenario::Iss, 1350.0, "iss mid-sun"),
        (Scenario::Iss, 2700.0, "iss sunset"),
        (Scenario::Iss, 4050.0, "iss mid-eclipse"),
    ];
    for (scenario, start_s, label) in cases {
        let t = all_max_time_to_violation_s(scenario, start_s, 600);
        eprintln!("calibration: all-max first violation, {label}: {t:?} s");
        let t = t.unwrap_or_else(|| panic!("{label}: all-max did not violate within 10 min"));
        assert!(
            t >= 5,
            "{label}: violation after {t} s is not a thermal process"
        );
    }
}

#[test]
fn all_min_never_violates_over_24_h() {
    for scenario in [Scenario::Ground, Scenario::Iss] {
        for seed in [0, 1, 2] {
            let mut plant = SimPlant::preset(scenario, seed).unwrap();
            plant.apply(&uniform(&plant, 0)).unwrap();
            let mut peak = f64::MIN;
            for _ in 0..86_400 {
                plant.step().unwrap();
                peak = peak.max(peak_c(&plant.read_sensors_c().unwrap()));
            }
            eprintln!("calibration: all-min 24 h peak, {scenario:?} seed {seed}: {peak:.1} °C");
            assert!(
                peak < plant.limit_c(),
                "{scenario:?}: all-min reached {peak} °C"
            );
            // The margin is a real one, not a hair's breadth.
            assert!(
                peak < plant.limit_c() - 2.0,
                "{scenario:?}: all-min peak {peak} °C"
            );
        }
    }
}

/// The peak reading over the second half of every sun and every eclipse phase, for a uniform
/// fixed operating point held for five orbits (the first orbit, a transient, is skipped).
fn iss_phase_peaks_c(opp_index: usize) -> (f64, f64) {
    let mut plant = SimPlant::preset(Scenario::Iss, 4).unwrap();
    plant.apply(&uniform(&plant, opp_index)).unwrap();
    let env = plant.config().environment.clone();
    let orbit_s = 5400.0;
    let (mut sun, mut eclipse) = (f64::MIN, f64::MIN);
    for _ in 0..(5 * 5400) {
        plant.step().unwrap();
        let t = plant.mission_time_s();
        if t < orbit_s {
            continue;
        }
        let phase = (t % orbit_s) / orbit_s; // sunrise at 0, sunset at ½
        let peak = peak_c(&plant.read_sensors_c().unwrap());
        if (0.25..0.5).contains(&phase) {
            sun = sun.max(peak);
        } else if phase >= 0.75 {
            eclipse = eclipse.max(peak);
        }
        debug_assert_eq!(env.in_sun(t), Some(phase < 0.5));
    }
    (sun, eclipse)
}

#[test]
fn best_fixed_setting_differs_between_sun_and_eclipse() {
    let limit = SimConfig::preset(Scenario::Iss).limit_c;
    let (mut best_sun, mut best_eclipse) = (None, None);
    for opp in 0..11 {
        let (sun, eclipse) = iss_phase_peaks_c(opp);
        eprintln!(
            "calibration: iss fixed opp {opp}: sun peak {sun:.1} °C, eclipse peak {eclipse:.1} °C"
        );
        if sun < limit {
            best_sun = Some(opp);
        }
        if eclipse < limit {
            best_eclipse = Some(opp);
        }
    }
    eprintln!("calibration: iss best fixed opp: sun {best_sun:?}, eclipse {best_eclipse:?}");
    let (sun, eclipse) = (best_sun.unwrap(), best_eclipse.unwrap());
    assert!(
        eclipse > sun,
        "eclipse {eclipse} must allow more than sun {sun}"
    );
    assert!(eclipse < 10, "all-max must not be safe even in eclipse");
}

#[test]
fn ground_best_fixed_setting_is_lower_at_night_than_by_day() {
    // Not a requirement of the brief, but the ground problem must be real too: the night's
    // warmer air costs operating points.
    let mut cfg = SimConfig::preset(Scenario::Ground);
    let limit = cfg.limit_c;
    let mut best = [None, None];
    for (slot, air_c) in [(0, 22.0), (1, 26.0)] {
        cfg.environment = EnvironmentConfig::Constant { temp_c: air_c };
        for opp in 0..11 {
            let mut plant = SimPlant::new(cfg.clone(), 2).unwrap();
            plant.apply(&uniform(&plant, opp)).unwrap();
            let mut peak = f64::MIN;
            for _ in 0..7200 {
                plant.step().unwrap();
                peak = peak.max(peak_c(&plant.read_sensors_c().unwrap()));
            }
            if peak < limit {
                best[slot] = Some(opp);
            }
        }
    }
    eprintln!(
        "calibration: ground best fixed opp: day (22 °C) {:?}, night peak (26 °C) {:?}",
        best[0], best[1]
    );
    assert!(best[0].unwrap() > best[1].unwrap());
}
