//! The observation vector the policy sees (our layout; the paper names its features, not their
//! encoding):
//!
//! | slice | length | value |
//! |---|---|---|
//! | temperatures | `num_sensors` | `T_k / limit` (1.0 = at the limit) |
//! | operating points | `num_managed` | `opp_index / (num_opps − 1)` ∈ [0, 1] |
//! | online flags | `num_managed` | 1.0 online, 0.0 offline |
//! | danger ratio | 1 | share of sensors with `T_k ≥ 0.9·limit` (within 10 % of the limit, the paper) |
//! | gradient | 1 | `(peak_t − peak_{t−1}) / 1 °C`, clamped to [−10, 10] |
//!
//! With 16 sensors and 15 managed cores that is 16 + 15 + 15 + 1 + 1 = 48 values.

use super::CoreSetting;

/// Length of the observation vector.
pub fn observation_dim(num_sensors: usize, num_managed: usize) -> usize {
    num_sensors + 2 * num_managed + 2
}

/// Share of sensors within 10 % of the limit (`T ≥ 0.9·limit`), in [0, 1].
pub fn danger_ratio(temps_c: &[f64], limit_c: f64) -> f64 {
    if temps_c.is_empty() {
        return 0.0;
    }
    temps_c.iter().filter(|&&t| t >= 0.9 * limit_c).count() as f64 / temps_c.len() as f64
}

/// Writes the observation into `out` (cleared first). `gradient_c_per_step` is the change of the
/// peak sensor over the last step, °C (0 at the start of an episode).
pub fn observation(
    temps_c: &[f64],
    settings: &[CoreSetting],
    num_opps: usize,
    limit_c: f64,
    gradient_c_per_step: f64,
    out: &mut Vec<f32>,
) {
    out.clear();
    out.extend(temps_c.iter().map(|t| (t / limit_c) as f32));
    let top = num_opps.saturating_sub(1).max(1) as f32;
    out.extend(settings.iter().map(|s| s.opp_index as f32 / top));
    out.extend(settings.iter().map(|s| if s.online { 1.0 } else { 0.0 }));
    out.push(danger_ratio(temps_c, limit_c) as f32);
    out.push(gradient_c_per_step.clamp(-10.0, 10.0) as f32);
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_matches_the_documented_table() {
        let temps = [54.0, 53.9, 30.0, 60.0];
        let settings = [
            CoreSetting {
                online: true,
                opp_index: 10,
            },
            CoreSetting {
                online: false,
                opp_index: 5,
            },
        ];
        let mut obs = Vec::new();
        observation(&temps, &settings, 11, 60.0, 25.0, &mut obs);
        assert_eq!(obs.len(), observation_dim(4, 2));
        assert_eq!(&obs[0..4], &[0.9, (53.9 / 60.0) as f32, 0.5, 1.0]);
        assert_eq!(&obs[4..6], &[1.0, 0.5]);
        assert_eq!(&obs[6..8], &[1.0, 0.0]);
        assert_eq!(obs[8], 0.5); // 54.0 and 60.0 are within 10 % of 60
        assert_eq!(obs[9], 10.0); // clamped
        assert_eq!(observation_dim(16, 15), 48);
    }
}
