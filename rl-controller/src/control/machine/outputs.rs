//! What the core tells: telemetry, record rows, episode summaries for the supervisor, and the
//! run's report.

use ipc_types::{EpisodeSummary as WireSummary, MAX_CORES, MAX_SENSORS, Telemetry};

use super::{ControllerCore, PeriodEnd};
use crate::checkpoint::CountersState;
use crate::control::record::{EpisodeRow, TelemetryRow, episode_row};
use crate::control::{FirstHours, RunReport};
use crate::plant::episode::EpisodeEnd;
use crate::plant::{EpisodeSummary, peak_c};
use crate::sac::AlphaMode;

impl ControllerCore {
    /// The telemetry of the period just ended; `period_ms` is its wall time so far.
    pub fn telemetry(&mut self, end: &PeriodEnd<'_>, period_ms: f32) -> Telemetry {
        let st = &mut self.state;
        st.worst_period_ms = st.worst_period_ms.max(period_ms);
        let new_peak = peak_c(end.temps_c);
        let mut t = Telemetry::empty();
        t.n_sensors = self.shape.n_sensors.min(MAX_SENSORS) as u32;
        t.n_cores = self.shape.n_cores.min(MAX_CORES) as u32;
        t.flags = (u32::from(!st.tracker.is_running()) * Telemetry::FLAG_COOLDOWN)
            | (u32::from(new_peak >= self.shape.limit_c) * Telemetry::FLAG_GUARD)
            | (u32::from(self.cfg.mode == AlphaMode::Supervised) * Telemetry::FLAG_SUPERVISED);
        t.step = st.step;
        t.episode = st.tracker.episode_index();
        t.episode_step = u32::try_from(st.tracker.steps_in_episode()).unwrap_or(u32::MAX);
        t.mission_time_s = end.time_s;
        t.alpha = self.sac.alpha();
        t.reward = self.reward;
        for (slot, v) in t.sensor_temp_c.iter_mut().zip(end.temps_c) {
            *slot = *v as f32;
        }
        for (i, s) in end.settings.iter().take(MAX_CORES).enumerate() {
            t.core_online[i] = u8::from(s.online);
            t.core_freq_khz[i] = if s.online {
                self.shape.opp_table_khz[s.opp_index]
            } else {
                0
            };
        }
        t.counters = wire_counters(&st.counters);
        t.period_ms = period_ms;
        t.worst_period_ms = st.worst_period_ms;
        t.cpu_util_pct = 100.0 * self.util;
        self.last_telemetry = t;
        t
    }

    /// What to publish while the shell waits for a decision at full speed: the last period's
    /// telemetry with the counters as they are now (decisions may have arrived meanwhile).
    pub fn waiting_telemetry(&self) -> Telemetry {
        let mut t = self.last_telemetry;
        t.counters = wire_counters(&self.state.counters);
        t
    }

    /// The `telemetry.csv` row of the period just ended. `env_c` and `sun` are the simulated
    /// environment's, if any.
    pub fn telemetry_row(
        &self,
        end: &PeriodEnd<'_>,
        env_c: Option<f64>,
        sun: Option<f64>,
    ) -> TelemetryRow {
        let online: Vec<u32> = end
            .settings
            .iter()
            .filter(|s| s.online)
            .map(|s| self.shape.opp_table_khz[s.opp_index])
            .collect();
        TelemetryRow {
            time_s: end.time_s,
            peak_c: peak_c(end.temps_c),
            mean_c: end.temps_c.iter().sum::<f64>() / end.temps_c.len().max(1) as f64,
            env_c,
            sun,
            cpu_util_pct: 100.0 * self.util,
            alpha: self.sac.alpha(),
            online_cores: online.len(),
            mean_freq_mhz: if online.is_empty() {
                0.0
            } else {
                online.iter().map(|&f| f64::from(f)).sum::<f64>() / online.len() as f64 / 1e3
            },
            episodes: self.state.metrics.full.episodes,
            violations: self.state.counters.violations,
        }
    }

    /// The run's report when it stops at `mission_time_s`, and the row of the episode still
    /// open, if any (it counts as ended by the run). The state itself is left as it is, so a
    /// checkpoint taken afterwards resumes the open episode.
    pub fn finish(
        &self,
        mission_time_s: f64,
        wall_s: f64,
        completed: bool,
    ) -> (RunReport, Option<EpisodeRow>) {
        let mut metrics = self.state.metrics.clone();
        let mut tracker = self.state.tracker.clone();
        let open = tracker.finish_run().map(|s| {
            metrics.record_episode(&s);
            episode_row(&s, self.sac.alpha(), self.state.episode_reward)
        });
        let c = &self.state.counters;
        let report = RunReport {
            steps: self.state.step,
            mission_time_s,
            violations: metrics.full.violations,
            episodes: metrics.full.episodes,
            episode_steps_mean: metrics.full.episode_steps_mean(),
            cpu_util_pct: metrics.full.cpu_util_pct(),
            cpu_util_range_pct: Some(metrics.full.cpu_util_range_pct()),
            first_4h: FirstHours {
                violations: metrics.first_4h.violations,
                episode_steps_mean: metrics.first_4h.episode_steps_mean(),
                cpu_util_pct: metrics.first_4h.cpu_util_pct(),
                cpu_util_range_pct: Some(metrics.first_4h.cpu_util_range_pct()),
            },
            alpha_accepted: c.alpha_accepted,
            alpha_rejected: c.alpha_rejected,
            deadline_overruns: c.deadline_overruns,
            final_alpha: self.sac.alpha(),
            wall_s,
            completed,
            period: None,
        };
        (report, open)
    }
}

fn wire_counters(c: &CountersState) -> ipc_types::telemetry::Counters {
    ipc_types::telemetry::Counters {
        deadline_overruns: c.deadline_overruns,
        alpha_accepted: c.alpha_accepted,
        alpha_rejected: c.alpha_rejected,
        violations: c.violations,
        guard_trips: c.guard_trips,
        summaries_published: c.summaries_published,
    }
}

/// The levers beyond α in force at an episode's end, for its wire summary.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct WireLevers {
    /// The target cost rate, where the learner has one.
    pub cost_target: Option<f64>,
    /// The reward's utilisation weight.
    pub utilisation_weight: f64,
    /// The reward's safety weight.
    pub safety_weight: f64,
}

pub(super) fn wire_summary(
    s: &EpisodeSummary,
    limit_c: f64,
    alpha: f64,
    reward_sum: f64,
    levers: WireLevers,
) -> WireSummary {
    let mut w = WireSummary::empty(s.index);
    w.flags = match s.end {
        EpisodeEnd::Terminated => WireSummary::FLAG_TERMINATED,
        EpisodeEnd::Truncated => WireSummary::FLAG_TRUNCATED,
        EpisodeEnd::RunEnded => 0,
    };
    w.mission_time_start_s = s.start_time_s;
    w.mission_time_end_s = s.end_time_s;
    w.iterations = u32::try_from(s.iterations).unwrap_or(u32::MAX);
    w.near_limit_iterations = u32::try_from(s.near_limit_iterations).unwrap_or(u32::MAX);
    w.danger_zone_pct = s.danger_pct;
    w.avg_gradient_c_per_step = s.avg_gradient_c_per_step;
    w.peak_temp_c = s.peak_c;
    w.cpu_util_pct = 100.0 * s.mean_cpu_util;
    w.limit_c = limit_c;
    w.alpha = alpha;
    w.reward_sum = reward_sum;
    if let Some(c) = levers.cost_target {
        w.flags |= WireSummary::FLAG_COST_TARGET;
        w.cost_target = c;
    }
    w.utilisation_weight = levers.utilisation_weight;
    w.safety_weight = levers.safety_weight;
    w
}
