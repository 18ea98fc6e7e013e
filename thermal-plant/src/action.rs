//! The action mapping: one continuous value per managed core, `a ∈ [−1, 1]` (SAC's tanh-squashed
//! output), to an online flag and an operating point (our choice):
//!
//! - `a < offline_below` → offline (the operating point is kept at 0, the safe level to come
//!   back at);
//! - otherwise `x = (a − offline_below) / (1 − offline_below) ∈ [0, 1]` and
//!   `opp_index = round(x · (num_opps − 1))`: the rest of the range maps linearly onto the table.
//!
//! Values outside [−1, 1] are clamped; a non-finite value maps to the safe setting.

use serde::{Deserialize, Serialize};

use super::CoreSetting;

/// Action-mapping parameters.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ActionMap {
    /// Threshold below which a core goes offline, in [−1, 1). Default −0.8: the bottom 10 % of the
    /// range, so offlining is a deliberate choice, not where exploration noise around 0 lands.
    pub offline_below: f64,
}

impl Default for ActionMap {
    fn default() -> Self {
        ActionMap {
            offline_below: -0.8,
        }
    }
}

impl ActionMap {
    /// Action dimension: one value per managed core.
    pub fn action_dim(num_managed: usize) -> usize {
        num_managed
    }

    /// Maps one action value to a core setting.
    pub fn to_setting(&self, a: f32, num_opps: usize) -> CoreSetting {
        if !a.is_finite() {
            return CoreSetting::SAFE;
        }
        // Compare in f32, the action's own precision, so that `a == offline_below` maps online.
        let a = a.clamp(-1.0, 1.0);
        if a < self.offline_below as f32 {
            return CoreSetting {
                online: false,
                opp_index: 0,
            };
        }
        let x = ((f64::from(a) - self.offline_below) / (1.0 - self.offline_below)).max(0.0);
        let top = num_opps.saturating_sub(1);
        CoreSetting {
            online: true,
            opp_index: ((x * top as f64).round() as usize).min(top),
        }
    }

    /// Maps a whole action vector into `out` (cleared first).
    pub fn to_settings(&self, action: &[f32], num_opps: usize, out: &mut Vec<CoreSetting>) {
        out.clear();
        out.extend(action.iter().map(|&a| self.to_setting(a, num_opps)));
    }

    /// The centre of the action interval that maps to `s` (for logging or seeding a buffer with
    /// baseline actions).
    pub fn to_action(&self, s: CoreSetting, num_opps: usize) -> f32 {
        if !s.online {
            return ((-1.0 + self.offline_below) / 2.0) as f32;
        }
        let top = num_opps.saturating_sub(1).max(1) as f64;
        let x = s.opp_index as f64 / top;
        (self.offline_below + x * (1.0 - self.offline_below)) as f32
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ends_of_the_range_map_to_offline_and_top() {
        let m = ActionMap::default();
        assert_eq!(
            m.to_setting(-1.0, 11),
            CoreSetting {
                online: false,
                opp_index: 0
            }
        );
        assert_eq!(
            m.to_setting(-0.8, 11),
            CoreSetting {
                online: true,
                opp_index: 0
            }
        );
        assert_eq!(
            m.to_setting(1.0, 11),
            CoreSetting {
                online: true,
                opp_index: 10
            }
        );
        assert_eq!(
            m.to_setting(7.0, 11),
            CoreSetting {
                online: true,
                opp_index: 10
            }
        );
        assert_eq!(m.to_setting(f32::NAN, 11), CoreSetting::SAFE);
        assert_eq!(
            m.to_setting(0.1, 11),
            CoreSetting {
                online: true,
                opp_index: 5
            }
        );
    }

    #[test]
    fn to_action_inverts_to_setting() {
        let m = ActionMap::default();
        for opp_index in 0..11 {
            let s = CoreSetting {
                online: true,
                opp_index,
            };
            assert_eq!(m.to_setting(m.to_action(s, 11), 11), s);
        }
        let off = CoreSetting {
            online: false,
            opp_index: 0,
        };
        assert_eq!(m.to_setting(m.to_action(off, 11), 11), off);
    }
}
