//! Environment profiles: the temperature the sink rejects heat to, as a function of mission time.
//!
//! - `ground`: rack air. Regulated at `day_temp_c` for `day_length_h` hours a day; unconditioned
//!   at night, when it drifts up by a smooth excursion `night_rise_c · sin²(π·τ)`, τ ∈ [0, 1] the
//!   fraction of the night elapsed (zero slope at both ends, peak mid-night). Period 24 h.
//! - `iss`: the payload's base plate. `T = T_ecl + (T_sun − T_ecl)·w(t) + A_drift·sin(2π t / P_drift)`
//!   with the smooth sun weight `w = ½(1 + tanh(k·(sin θ − cos(π·f_sun))))`, θ the orbit angle
//!   measured so that θ = π/2 is mid-sun. `w > ½` exactly for a fraction `f_sun` of each orbit;
//!   `k` sets how sharp sunrise and sunset are (k = 4: ≈11 min from 10 % to 90 %).
//! - `constant`: a fixed temperature (tests, bench-top runs).
//!
//! Profiles are pure functions of time, so they need no state in checkpoints.

use std::f64::consts::PI;

use serde::{Deserialize, Serialize};

use crate::error::ConfigError;

/// Seconds in a day: the ground profile's period.
pub const DAY_S: f64 = 86_400.0;

/// The environment the sink rejects heat to.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase", deny_unknown_fields)]
pub enum EnvironmentConfig {
    /// Fan-cooled rack in a lab whose air conditioning runs 10 h a day.
    Ground {
        /// Regulated air temperature during the day, °C. Default 22: a conditioned lab.
        day_temp_c: f64,
        /// Peak rise of the unconditioned night air above `day_temp_c`, K. Default 4: a closed
        /// room with running equipment and no air conditioning.
        night_rise_c: f64,
        /// Time of day the air conditioning starts, h. Default 8.
        day_start_h: f64,
        /// Hours a day the air is conditioned. Default 10 (the paper).
        day_length_h: f64,
        /// Time of day at mission time 0, h. Default 8: runs start with the working day, so the
        /// paper's "first 4 h" are conditioned.
        start_time_of_day_h: f64,
    },
    /// ISS external payload: heat pipe to a base plate that follows the orbit.
    Iss {
        /// Base-plate plateau in eclipse, °C. Default 10.
        eclipse_temp_c: f64,
        /// Base-plate plateau in sun, °C. Default 22: a 12 K orbital swing around 16 °C, an
        /// external payload interface plate with thermal inertia.
        sun_temp_c: f64,
        /// Orbit period, s. Default 5400 (90 min, the paper).
        orbit_period_s: f64,
        /// Fraction of the orbit in sun. Default 0.5 (≈45 min sun, ≈45 min eclipse, the paper).
        sun_fraction: f64,
        /// Sharpness k of sunrise/sunset, dimensionless. Default 4: smooth transitions of ≈11 min
        /// (10 %–90 %), the plate's own inertia.
        transition_sharpness: f64,
        /// Amplitude of the slow drift, K. Default 1.5: β-angle and attitude changes over days.
        drift_amplitude_c: f64,
        /// Period of the slow drift, s. Default 259 200 (3 days).
        drift_period_s: f64,
        /// Orbit phase at mission time 0, as a fraction of the orbit after sunrise. Default 0
        /// (the mission starts at sunrise).
        start_phase: f64,
    },
    /// A constant temperature.
    Constant {
        /// The temperature, °C.
        temp_c: f64,
    },
}

impl EnvironmentConfig {
    /// The ground preset.
    pub fn ground_default() -> Self {
        EnvironmentConfig::Ground {
            day_temp_c: 22.0,
            night_rise_c: 4.0,
            day_start_h: 8.0,
            day_length_h: 10.0,
            start_time_of_day_h: 8.0,
        }
    }

    /// The ISS preset.
    pub fn iss_default() -> Self {
        EnvironmentConfig::Iss {
            eclipse_temp_c: 10.0,
            sun_temp_c: 22.0,
            orbit_period_s: 5400.0,
            sun_fraction: 0.5,
            transition_sharpness: 4.0,
            drift_amplitude_c: 1.5,
            drift_period_s: 3.0 * DAY_S,
            start_phase: 0.0,
        }
    }

    /// Environment temperature at mission time `time_s`, °C.
    pub fn temp_c(&self, time_s: f64) -> f64 {
        match *self {
            EnvironmentConfig::Ground {
                day_temp_c,
                night_rise_c,
                day_start_h,
                day_length_h,
                start_time_of_day_h,
            } => {
                let hour = (start_time_of_day_h + time_s / 3600.0).rem_euclid(24.0);
                let since_day_start_h = (hour - day_start_h).rem_euclid(24.0);
                if since_day_start_h < day_length_h {
                    day_temp_c
                } else {
                    let night_h = 24.0 - day_length_h;
                    let tau = (since_day_start_h - day_length_h) / night_h;
                    day_temp_c + night_rise_c * (PI * tau).sin().powi(2)
                }
            }
            EnvironmentConfig::Iss {
                eclipse_temp_c,
                sun_temp_c,
                drift_amplitude_c,
                drift_period_s,
                ..
            } => {
                let w = self.sun_weight(time_s).unwrap_or(0.0);
                eclipse_temp_c
                    + (sun_temp_c - eclipse_temp_c) * w
                    + drift_amplitude_c * (2.0 * PI * time_s / drift_period_s).sin()
            }
            EnvironmentConfig::Constant { temp_c } => temp_c,
        }
    }

    /// ISS only: the smooth sun weight w ∈ (0, 1) (w > ½ means sun). `None` for other profiles.
    pub fn sun_weight(&self, time_s: f64) -> Option<f64> {
        match *self {
            EnvironmentConfig::Iss {
                orbit_period_s,
                sun_fraction,
                transition_sharpness,
                start_phase,
                ..
            } => {
                let theta = 2.0 * PI * (time_s / orbit_period_s + start_phase) + PI / 2.0
                    - PI * sun_fraction;
                let x = transition_sharpness * (theta.sin() - (PI * sun_fraction).cos());
                Some(0.5 * (1.0 + x.tanh()))
            }
            _ => None,
        }
    }

    /// ISS only: whether the payload is in sun at `time_s` (w > ½). `None` for other profiles.
    pub fn in_sun(&self, time_s: f64) -> Option<bool> {
        self.sun_weight(time_s).map(|w| w > 0.5)
    }

    /// The profile's dominant period, s: 24 h (ground), the orbit (ISS; the slow drift comes on
    /// top), `None` for a constant.
    pub fn period_s(&self) -> Option<f64> {
        match *self {
            EnvironmentConfig::Ground { .. } => Some(DAY_S),
            EnvironmentConfig::Iss { orbit_period_s, .. } => Some(orbit_period_s),
            EnvironmentConfig::Constant { .. } => None,
        }
    }

    /// Checks physical ranges.
    pub fn validate(&self) -> Result<(), ConfigError> {
        let bad = |field, reason: &str| {
            Err(ConfigError::Invalid {
                field,
                reason: reason.to_string(),
            })
        };
        match *self {
            EnvironmentConfig::Ground {
                day_temp_c,
                night_rise_c,
                day_start_h,
                day_length_h,
                start_time_of_day_h,
            } => {
                if !(day_temp_c.is_finite() && night_rise_c.is_finite()) {
                    return bad("environment.day_temp_c", "and night_rise_c must be finite");
                }
                if !(0.0..24.0).contains(&day_length_h) {
                    return bad("environment.day_length_h", "must be in [0, 24)");
                }
                if !(0.0..24.0).contains(&day_start_h)
                    || !(0.0..24.0).contains(&start_time_of_day_h)
                {
                    return bad(
                        "environment.day_start_h",
                        "and start_time_of_day_h must be in [0, 24)",
                    );
                }
            }
            EnvironmentConfig::Iss {
                eclipse_temp_c,
                sun_temp_c,
                orbit_period_s,
                sun_fraction,
                transition_sharpness,
                drift_amplitude_c,
                drift_period_s,
                start_phase,
            } => {
                if !(eclipse_temp_c.is_finite()
                    && sun_temp_c.is_finite()
                    && drift_amplitude_c.is_finite())
                {
                    return bad(
                        "environment.sun_temp_c",
                        "eclipse_temp_c and drift_amplitude_c must be finite",
                    );
                }
                if !(orbit_period_s > 0.0 && drift_period_s > 0.0) {
                    return bad(
                        "environment.orbit_period_s",
                        "and drift_period_s must be > 0",
                    );
                }
                if !(sun_fraction > 0.0 && sun_fraction < 1.0) {
                    return bad("environment.sun_fraction", "must be in (0, 1)");
                }
                if !(transition_sharpness > 0.0 && transition_sharpness.is_finite()) {
                    return bad("environment.transition_sharpness", "must be finite and > 0");
                }
                if !start_phase.is_finite() {
                    return bad("environment.start_phase", "must be finite");
                }
            }
            EnvironmentConfig::Constant { temp_c } => {
                if !temp_c.is_finite() {
                    return bad("environment.temp_c", "must be finite");
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ground_ambient_has_a_24_h_period_and_a_10_h_regulated_day() {
        let env = EnvironmentConfig::ground_default();
        let mut regulated_s = 0.0;
        let mut max_c: f64 = f64::MIN;
        for i in 0..(24 * 60) {
            let t = i as f64 * 60.0 + 17.0;
            let a = env.temp_c(t);
            assert!((env.temp_c(t + DAY_S) - a).abs() < 1e-9);
            assert!((env.temp_c(t + 5.0 * DAY_S) - a).abs() < 1e-9);
            if a == 22.0 {
                regulated_s += 60.0;
            }
            max_c = max_c.max(a);
        }
        assert_eq!(regulated_s, 10.0 * 3600.0);
        assert!((max_c - 26.0).abs() < 0.01, "night peak {max_c}");
        // Not a shorter period: half a day later the profile differs.
        assert!((env.temp_c(0.0) - env.temp_c(DAY_S / 2.0 + 3600.0)).abs() > 1.0);
    }

    #[test]
    fn ground_night_drift_is_smooth() {
        let env = EnvironmentConfig::ground_default();
        for i in 0..86_400 {
            let t = i as f64;
            assert!(
                (env.temp_c(t + 1.0) - env.temp_c(t)).abs() < 0.01,
                "jump at {t}"
            );
        }
    }

    #[test]
    fn iss_base_plate_follows_a_90_min_orbit_with_45_min_of_sun() {
        let env = EnvironmentConfig::iss_default();
        let orbit = 5400.0;
        let (mut sun_s, mut w_prev): (f64, f64) = (0.0, env.sun_weight(0.0).unwrap());
        for i in 0..5400 {
            let t = i as f64 + 0.5;
            let w = env.sun_weight(t).unwrap();
            assert!((env.sun_weight(t + orbit).unwrap() - w).abs() < 1e-9);
            assert!((w - w_prev).abs() < 0.01, "sun weight jumps at {t}");
            w_prev = w;
            if env.in_sun(t).unwrap() {
                sun_s += 1.0;
            }
        }
        assert!((sun_s - 2700.0).abs() <= 1.0, "sun {sun_s} s per orbit");
        // Plateaus reach the configured temperatures (drift is zero at t = 0 and small early on).
        assert!((env.temp_c(1350.0) - 22.0).abs() < 0.1);
        assert!((env.temp_c(4050.0) - 10.0).abs() < 0.2);
        // Sun first, at sunrise the weight is one half.
        assert!((env.sun_weight(0.0).unwrap() - 0.5).abs() < 1e-9);
    }

    #[test]
    fn iss_drift_is_slow_and_periodic_over_days() {
        let env = EnvironmentConfig::iss_default();
        let drift_period = 3.0 * DAY_S;
        // The full profile repeats with the least common multiple of orbit and drift periods:
        // 3 days is exactly 48 orbits.
        for t in [0.0, 1234.5, 40_000.0] {
            assert!((env.temp_c(t + drift_period) - env.temp_c(t)).abs() < 1e-6);
        }
        // Over one orbit the drift moves the plateau by at most 2π·A·P_orbit/P_drift.
        let bound = 2.0 * PI * 1.5 * 5400.0 / drift_period + 1e-9;
        for i in 0..200 {
            let t = i as f64 * 977.0;
            assert!((env.temp_c(t + 5400.0) - env.temp_c(t)).abs() <= bound);
        }
    }

    #[test]
    fn other_sun_fraction_gives_that_share_of_sun() {
        let mut env = EnvironmentConfig::iss_default();
        if let EnvironmentConfig::Iss { sun_fraction, .. } = &mut env {
            *sun_fraction = 0.6;
        }
        let sun = (0..5400)
            .filter(|i| env.in_sun(*i as f64 + 0.5) == Some(true))
            .count();
        assert!((sun as f64 - 0.6 * 5400.0).abs() <= 1.0, "{sun}");
    }
}
