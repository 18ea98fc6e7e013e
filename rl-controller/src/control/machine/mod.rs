//! The controller's core: one control period as a state machine without I/O.
//!
//! [`ControllerCore`] owns everything that changes from one period to the next (the learner,
//! and in [`CoreState`] the replay buffer, the episode tracker, the metrics, the counters, the
//! α intake, the decisions waiting for their mission time, the episode's reward sum, the step
//! count and the random stream). It never touches a port, a file, a clock or the plant: the
//! shell in `run.rs` reads the sensors, receives decisions, measures time, and hands the core
//! what it got; the core answers with what to do (core settings) and what to tell (episode
//! summaries, telemetry, record rows).
//!
//! A control period is two calls, because the plant advances between them:
//!
//! 1. [`ControllerCore::begin_period`]: applies the decisions that are due, then the hard
//!    thermal guard (peak ≥ limit → safe state, before the policy is even asked), else in an
//!    episode observe → act (batch 1, no gradients), else cool down in the safe state;
//! 2. the shell applies the [`Actuation`] and advances the plant one period;
//! 3. [`ControllerCore::end_period`]: reward, episode bookkeeping, replay, the episode's
//!    summary when it ends, and then (decide first, learn after) the SAC update.
//!
//! Decisions arrive in between through [`ControllerCore::offer`], which checks them
//! (`crate::alpha_intake`) and queues the accepted ones for `asked_at + latency`.
//!
//! The checkpoint is [`CoreState`] serialised next to the learner's tensors, so a field added
//! to the state cannot be forgotten in it.
//!
//! The learner guards itself: an update whose critic, actor or α loss, or whose α, is not
//! finite stops learning for the rest of the process, with an error naming it, and puts back
//! the last weights known to be finite (a copy taken before the first update and every
//! [`FINITE_COPY_EVERY`] updates after, when its losses were finite). The policy goes on acting
//! with those weights, and the thermal guard, which never asks the learner, stays in force.

use std::collections::BTreeSet;

use ipc_types::{Lever, LeverDecision, Telemetry, ToolAction};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use tracing::{error, info, warn};

use super::config::AlphaSemantics;
use super::learner::{self, Learner, LearnerVariantState, ResidualPid};
use super::levers::{self, LeverState};
use super::pending::{Pending, PendingQueue};
use super::record::{AlphaRow, episode_row};
use crate::alpha_intake::{AlphaIntake, cause_name};
use crate::checkpoint::{CountersState, LearnerState, RestoreError};
use crate::plant::episode::{EpisodeEnd, EpisodeSummary};
use crate::plant::{
    CoreSetting, EpisodeEvent, EpisodeTracker, RunMetrics, cpu_utilisation, cpu_utilisation_range,
    observation, observation_dim, peak_c,
};
use crate::sac::{AlphaMode, ReplayBuffer, Sac, UpdateStats};

/// Updates between the copies of the learner a diverged update falls back to (a copy is a few
/// MB with the default widths: every 1000 updates it costs nothing measurable).
pub const FINITE_COPY_EVERY: u64 = 1000;

/// What is not finite in an update, if anything.
fn non_finite(s: &UpdateStats) -> Option<&'static str> {
    if !s.critic_loss.is_finite() {
        Some("critic loss")
    } else if !s.actor_loss.is_finite() {
        Some("actor loss")
    } else if s.alpha_loss.is_some_and(|x| !x.is_finite()) {
        Some("α loss")
    } else if !s.alpha.is_finite() {
        Some("α")
    } else {
        None
    }
}

mod outputs;
#[cfg(test)]
mod tests;
mod types;

pub use types::{
    Actuation, Begin, CoreConfig, CoreState, EndedEpisode, Offer, PeriodEnd, PeriodStart,
    PlantShape,
};

/// Why [`ControllerCore::resume`] refused a checkpoint: it was made for another controller.
/// The run starts fresh instead; to resume it, run with the plant and `[sac]` settings (network
/// widths) the checkpoint was made with.
#[derive(Debug, thiserror::Error)]
pub enum ResumeError {
    /// The replay buffer's observation or action width is not the plant's.
    #[error("replay buffer is for obs/act {replay:?}, the controller has ({obs_dim}, {act_dim})")]
    ReplayShape {
        /// The buffer's (observation, action) widths.
        replay: (usize, usize),
        /// The controller's observation width (from the plant's sensors and cores).
        obs_dim: usize,
        /// The controller's action width (the plant's managed cores).
        act_dim: usize,
    },
    /// The learner's tensors do not fit the networks.
    #[error(transparent)]
    Learner(#[from] RestoreError),
}

/// State of one period between its two calls (never in a checkpoint: checkpoints are taken
/// between periods).
#[derive(Debug, Clone)]
struct OpenPeriod {
    peak_c: f64,
    action: Option<Vec<f32>>,
}

/// The controller without I/O. See the module documentation.
pub struct ControllerCore {
    cfg: CoreConfig,
    shape: PlantShape,
    sac: Sac,
    state: CoreState,
    open: Option<OpenPeriod>,
    obs: Vec<f32>,
    next_obs: Vec<f32>,
    reward: f64,
    util: f64,
    last_telemetry: Telemetry,
    /// The learner as it was at its last update known to be finite (see the module docs).
    last_finite: Option<(u64, LearnerState)>,
    /// Why learning stopped, if it did.
    learning_stopped: Option<String>,
    /// `residual-pid`'s PID (None for the other learners).
    residual: Option<ResidualPid>,
}

impl ControllerCore {
    /// A fresh core. Seeds libtorch before the networks are built (their initial weights come
    /// from its generator) and again after, as a resumed core does.
    pub fn new(cfg: CoreConfig, shape: PlantShape) -> Self {
        let obs_dim = observation_dim(shape.n_sensors, shape.n_cores);
        tch::manual_seed(cfg.seed as i64);
        let sac = Sac::new(&cfg.sac, obs_dim, shape.n_cores, cfg.mode);
        let state = CoreState {
            step: 0,
            replay: ReplayBuffer::new(cfg.sac.buffer_size, obs_dim, shape.n_cores),
            tracker: EpisodeTracker::new(cfg.episode.clone(), shape.limit_c),
            metrics: RunMetrics::new(),
            counters: CountersState::default(),
            intake: AlphaIntake::new(cfg.sac.alpha_min, cfg.sac.alpha_max, cfg.timing.window_s),
            pending: PendingQueue::default(),
            answered: BTreeSet::new(),
            expected: BTreeSet::new(),
            episode_reward: 0.0,
            prev_peak_c: None,
            worst_period_ms: 0.0,
            rng: ChaCha8Rng::seed_from_u64(cfg.seed ^ 0x5eed),
            variant: LearnerVariantState::new(&cfg.learner),
            levers: LeverState::default(),
        };
        Self::assemble(cfg, shape, sac, state)
    }

    /// A core continuing from a checkpoint's learner and state. Refused (with the reason) when
    /// the checkpoint was made for other shapes.
    pub fn resume(
        cfg: CoreConfig,
        shape: PlantShape,
        learner: &LearnerState,
        state: CoreState,
    ) -> Result<Self, ResumeError> {
        let obs_dim = observation_dim(shape.n_sensors, shape.n_cores);
        if state.replay.dims() != (obs_dim, shape.n_cores) {
            return Err(ResumeError::ReplayShape {
                replay: state.replay.dims(),
                obs_dim,
                act_dim: shape.n_cores,
            });
        }
        tch::manual_seed(cfg.seed as i64);
        let mut sac = Sac::new(&cfg.sac, obs_dim, shape.n_cores, cfg.mode);
        learner.restore(&mut sac)?;
        Ok(Self::assemble(cfg, shape, sac, state))
    }

    fn assemble(cfg: CoreConfig, shape: PlantShape, mut sac: Sac, state: CoreState) -> Self {
        if let AlphaSemantics::Fixed(a) = cfg.alpha {
            sac.fix_alpha(a);
        }
        // libtorch's generator (the policy's sampling noise) cannot be saved: it is re-seeded
        // from the seed and the step, so a fresh run and a resumed one are each reproducible.
        tch::manual_seed((cfg.seed ^ state.step.wrapping_mul(0x9e37_79b9)) as i64);
        let obs_dim = observation_dim(shape.n_sensors, shape.n_cores);
        let residual = ResidualPid::new(
            &cfg.learner,
            shape.limit_c,
            shape.opp_table_khz.len(),
            shape.n_cores,
            &state.variant.pid_peaks,
        );
        Self {
            cfg,
            shape,
            sac,
            state,
            open: None,
            obs: Vec::with_capacity(obs_dim),
            next_obs: Vec::with_capacity(obs_dim),
            reward: 0.0,
            util: 0.0,
            last_telemetry: Telemetry::empty(),
            last_finite: None,
            learning_stopped: None,
            residual,
        }
    }

    /// Why learning stopped (a non-finite update), if it did.
    pub fn learning_stopped(&self) -> Option<&str> {
        self.learning_stopped.as_deref()
    }

    /// The state a checkpoint stores.
    pub fn state(&self) -> &CoreState {
        &self.state
    }

    /// The learner.
    pub fn sac(&self) -> &Sac {
        &self.sac
    }

    /// The plant's shape.
    pub fn shape(&self) -> &PlantShape {
        &self.shape
    }

    /// Control periods done.
    pub fn step(&self) -> u64 {
        self.state.step
    }

    fn supervised(&self) -> bool {
        self.cfg.mode == AlphaMode::Supervised
    }

    /// Takes one decision from the supervisor, received at mission time `now_s`: in supervised
    /// mode it is checked and, if accepted, queued for `asked_at + latency`; a rejection is
    /// counted and returned as a row.
    pub fn offer(&mut self, d: &LeverDecision, now_s: f64) -> Offer {
        self.state.answered.insert(d.window_id);
        if !self.supervised() {
            info!(window = d.window_id, "alpha ignored: auto mode");
            return Offer::Ignored;
        }
        match self.state.intake.offer(d, now_s, self.cfg.levers) {
            Ok(accepted) => {
                self.state.counters.alpha_accepted += 1;
                let due_s = self
                    .cfg
                    .timing
                    .latency
                    .due_s(&d.asked(), self.cfg.speed_factor.min(1e9));
                self.state.pending.push(Pending::new(due_s, accepted, d));
                Offer::Queued
            }
            Err(err) => {
                self.state.counters.alpha_rejected += 1;
                warn!(window = d.window_id, cause = cause_name(&err), error = %err, "alpha rejected");
                Offer::Rejected(AlphaRow {
                    window: d.window_id,
                    asked_at_s: d.asked_at_s,
                    applied_at_s: None,
                    tool: d
                        .tool()
                        .map_or_else(|| format!("code {}", d.tool), |t| t.name().to_owned()),
                    alpha: None,
                    latency_s: None,
                    inference_s: d.latency_s,
                    status: format!("rejected:{}", cause_name(&err)),
                    lever: d.tool().map(|t| t.lever().as_str().to_owned()),
                    value: None,
                })
            }
        }
    }

    /// Counts `n` decisions that were dropped on receipt for another schema version (by the
    /// shell's [`ipc_types::Inbox`]) as rejections with cause `wrong_schema`.
    pub fn reject_wrong_schema(&mut self, n: u64) {
        if n > 0 {
            self.state.counters.alpha_rejected += n;
            self.state.intake.count_rejection("wrong_schema", n);
            warn!(dropped = n, cause = "wrong_schema", "alpha rejected");
        }
    }

    /// The windows whose decision the shell should wait for now (bounded, and only while the
    /// supervisor is alive): only at full speed, in supervised mode, with a known window, for
    /// windows that have closed, had an episode summary and got no decision yet. Empty in
    /// real time: the controller never waits on the supervisor there.
    pub fn windows_to_await(&self, now_s: f64) -> Vec<u64> {
        match self.cfg.timing.window_s {
            Some(window_s) if self.supervised() && !self.cfg.speed_factor.is_finite() => self
                .state
                .expected
                .iter()
                .copied()
                .filter(|&k| {
                    (k + 1) as f64 * window_s <= now_s && !self.state.answered.contains(&k)
                })
                .collect(),
            _ => Vec::new(),
        }
    }

    /// Whether some decision arrived for `window`.
    pub fn is_answered(&self, window: u64) -> bool {
        self.state.answered.contains(&window)
    }

    /// Stops expecting a decision for `window` (it arrived, or the wait gave up).
    pub fn stop_awaiting(&mut self, window: u64) {
        self.state.expected.remove(&window);
    }

    /// The first half of a period: due decisions and the schedules, then guard, act or cool
    /// down.
    pub fn begin_period(&mut self, input: &PeriodStart<'_>) -> Begin {
        let now_s = input.now_s;
        let mut applied = self.apply_due_decisions(now_s);
        applied.extend(self.apply_schedules(now_s));
        let peak = peak_c(input.temps_c);
        let guard = self
            .cfg
            .episode
            .violation
            .violates(peak, self.shape.limit_c);
        let (actuation, action) = if guard {
            self.state.counters.guard_trips += 1;
            (Actuation::Safe, None)
        } else if self.state.tracker.try_start(peak, now_s) {
            let (settings, a) = self.act(input, peak);
            (Actuation::Apply(settings), Some(a))
        } else {
            (Actuation::Safe, None)
        };
        self.open = Some(OpenPeriod {
            peak_c: peak,
            action,
        });
        Begin {
            actuation,
            applied,
            guard,
        }
    }

    /// The value of `lever` in force now.
    pub fn lever_value(&self, lever: Lever) -> f64 {
        let configured = match lever {
            Lever::Alpha => return self.sac.alpha(),
            Lever::CostTarget => self.cfg.learner.cfg.cost_target,
            Lever::UtilisationWeight => self.cfg.reward.utilisation_weight,
            Lever::SafetyWeight => self.cfg.reward.safety_weight,
        };
        self.state.levers.get(lever).unwrap_or(configured)
    }

    /// Applies the decisions due at `now_s` to their levers, in order; their record rows.
    fn apply_due_decisions(&mut self, now_s: f64) -> Vec<AlphaRow> {
        let mut applied = Vec::new();
        for p in self.state.pending.take_due(now_s) {
            let lever = p.tool.lever();
            let alpha = match (lever, p.tool.action()) {
                (Lever::Alpha, ToolAction::Reset) => Some(self.cfg.sac.reset_alpha),
                (Lever::Alpha, ToolAction::Set) => p.value,
                (_, ToolAction::Keep) => None,
                (_, ToolAction::Reset) => {
                    self.state.levers.set(lever, None);
                    None
                }
                (_, ToolAction::Set) => {
                    self.state.levers.set(lever, p.value);
                    None
                }
            };
            match (alpha, self.cfg.alpha) {
                (Some(a), AlphaSemantics::Tune) => self.sac.write_alpha(a),
                (Some(a), _) => self.sac.set_alpha(a),
                (None, _) => {}
            }
            let value = self.lever_value(lever);
            let alpha = self.sac.alpha();
            let (window, tool, asked_at_s) = (p.window, p.tool.name(), p.asked_at_s);
            let latency_s = p.inference_s;
            // α's message is the one the paper's supervisor has always had.
            if lever == Lever::Alpha {
                info!(
                    window,
                    tool,
                    alpha,
                    asked_at_s,
                    applied_at_s = now_s,
                    latency_s,
                    "alpha applied"
                );
            } else {
                info!(
                    window,
                    tool,
                    lever = lever.as_str(),
                    value,
                    alpha,
                    asked_at_s,
                    applied_at_s = now_s,
                    latency_s,
                    "lever applied"
                );
            }
            applied.push(AlphaRow {
                window: p.window,
                asked_at_s: p.asked_at_s,
                applied_at_s: Some(now_s),
                tool: p.tool.name().to_owned(),
                alpha: Some(self.sac.alpha()),
                latency_s: Some(now_s - p.asked_at_s),
                inference_s: p.inference_s,
                status: "applied".to_owned(),
                lever: Some(lever.as_str().to_owned()),
                value: Some(value),
            });
        }
        applied
    }

    /// Moves the scheduled levers whose schedule's value at `now_s` differs from the value in
    /// force (α fixed there, automatic tuning off, as `fixed:A` does); a record row for each
    /// move, with tool `schedule` and no window.
    fn apply_schedules(&mut self, now_s: f64) -> Vec<AlphaRow> {
        if self.cfg.schedules.is_empty() {
            return Vec::new();
        }
        let moves = self
            .state
            .levers
            .scheduled(&self.cfg.schedules, now_s, |l| self.lever_value(l));
        moves
            .into_iter()
            .map(|(lever, v)| {
                match lever {
                    Lever::Alpha => self.sac.fix_alpha(v),
                    _ => self.state.levers.set(lever, Some(v)),
                }
                let value = self.lever_value(lever);
                info!(
                    lever = lever.as_str(),
                    value, now_s, "schedule moved a lever"
                );
                AlphaRow {
                    window: 0,
                    asked_at_s: now_s,
                    applied_at_s: Some(now_s),
                    tool: "schedule".to_owned(),
                    alpha: Some(self.sac.alpha()),
                    latency_s: Some(0.0),
                    inference_s: 0.0,
                    status: "applied".to_owned(),
                    lever: Some(lever.as_str().to_owned()),
                    value: Some(value),
                }
            })
            .collect()
    }

    /// In an episode, under the guard: observes, then acts (uniformly at random during the
    /// warm-up, else the policy). The core settings to apply and the action they come from.
    fn act(&mut self, input: &PeriodStart<'_>, peak: f64) -> (Vec<CoreSetting>, Vec<f32>) {
        let prev_peak = self.state.prev_peak_c.unwrap_or(peak);
        let n_opps = self.shape.opp_table_khz.len();
        if self.state.tracker.steps_in_episode() == 0 {
            self.state.episode_reward = 0.0;
            if let Some(r) = self.residual.as_mut() {
                r.reset(&mut self.state.variant.pid_peaks);
            }
        }
        observation(
            input.temps_c,
            input.settings,
            n_opps,
            self.shape.limit_c,
            peak - prev_peak,
            &mut self.obs,
        );
        let warm_up =
            self.state.replay.len() < self.cfg.sac.learning_starts && self.sac.updates() == 0;
        let a: Vec<f32> = if warm_up {
            (0..self.shape.n_cores)
                .map(|_| self.state.rng.random_range(-1.0f32..=1.0))
                .collect()
        } else {
            self.sac.act(&self.obs, false)
        };
        let mut settings = Vec::with_capacity(self.shape.n_cores);
        learner::settings(
            self.residual.as_mut(),
            &mut self.state.variant.pid_peaks,
            &self.cfg.action,
            input.temps_c,
            &a,
            n_opps,
            &mut settings,
        );
        (settings, a)
    }

    /// The second half of a period: the outcome, the episode's end if it ended, then one SAC
    /// update (after the decision has been applied). Returns the episode that ended, if any.
    pub fn end_period(&mut self, end: &PeriodEnd<'_>) -> Option<EndedEpisode> {
        let open = self.open.take().unwrap_or(OpenPeriod {
            peak_c: peak_c(end.temps_c),
            action: None,
        });
        let util = cpu_utilisation(end.settings, &self.shape.opp_table_khz);
        let t_s = end.time_s;
        let new_peak = peak_c(end.temps_c);
        let st = &mut self.state;
        st.prev_peak_c = Some(open.peak_c);
        let util_range = cpu_utilisation_range(end.settings, &self.shape.opp_table_khz);
        st.metrics.record_step(t_s, util, util_range, new_peak);
        st.step += 1;
        let (reward, ended) = match &open.action {
            Some(action) => self.record_transition(end, open.peak_c, action, new_peak, util),
            None => (0.0, None),
        };
        self.reward = reward;
        self.util = util;
        // Learn, after the decision has been applied.
        self.learn();
        ended
    }

    /// In an episode: the period's reward, its step of the episode, its transition in the
    /// replay buffer; the reward, and the episode if it ended.
    fn record_transition(
        &mut self,
        end: &PeriodEnd<'_>,
        old_peak: f64,
        action: &[f32],
        new_peak: f64,
        util: f64,
    ) -> (f64, Option<EndedEpisode>) {
        let limit_c = self.shape.limit_c;
        let n_opps = self.shape.opp_table_khz.len();
        let st = &mut self.state;
        let reward = st.levers.reward(&self.cfg.reward).reward(
            new_peak,
            limit_c,
            util,
            self.cfg.episode.violation,
        );
        let learned = learner::learned_reward(
            &self.cfg.learner,
            st.levers.cost_target,
            &mut st.variant,
            reward,
            new_peak,
            limit_c,
            self.cfg.episode.violation,
        );
        st.episode_reward += reward;
        let event = st.tracker.record_step(new_peak, util, end.time_s);
        let (terminated, truncated) = match &event {
            EpisodeEvent::Ended(s) => (
                s.end == EpisodeEnd::Terminated,
                s.end == EpisodeEnd::Truncated,
            ),
            EpisodeEvent::Continuing => (false, false),
        };
        observation(
            end.temps_c,
            end.settings,
            n_opps,
            limit_c,
            new_peak - old_peak,
            &mut self.next_obs,
        );
        st.replay.push(
            &self.obs,
            action,
            learned as f32,
            &self.next_obs,
            terminated,
            truncated,
        );
        let ended = match event {
            EpisodeEvent::Ended(s) => Some(self.episode_ended(&s)),
            EpisodeEvent::Continuing => None,
        };
        (reward, ended)
    }

    /// Books an episode that ended (metrics, counters, the window whose decision is now
    /// expected) and makes its record row and wire summary.
    fn episode_ended(&mut self, s: &EpisodeSummary) -> EndedEpisode {
        let limit_c = self.shape.limit_c;
        let levers = outputs::WireLevers {
            cost_target: (self.cfg.learner.kind == Learner::SacLagrangian)
                .then(|| self.lever_value(Lever::CostTarget)),
            utilisation_weight: self.lever_value(Lever::UtilisationWeight),
            safety_weight: self.lever_value(Lever::SafetyWeight),
        };
        let st = &mut self.state;
        st.metrics.record_episode(s);
        if s.violated {
            st.counters.violations += 1;
            st.levers
                .note_violation(s.end_time_s, levers::memory_s(&self.cfg.schedules));
        }
        let alpha = self.sac.alpha();
        let row = episode_row(s, alpha, st.episode_reward);
        let wire = outputs::wire_summary(s, limit_c, alpha, st.episode_reward, levers);
        st.counters.summaries_published += 1;
        if let Some(window_s) = self.cfg.timing.window_s {
            st.expected.insert((s.end_time_s / window_s).floor() as u64);
        }
        info!(
            episode = s.index,
            steps = s.iterations,
            violated = s.violated,
            start_time_s = s.start_time_s,
            end_time_s = s.end_time_s,
            peak_c = s.peak_c,
            cpu_util_pct = 100.0 * s.mean_cpu_util,
            alpha,
            "episode ended"
        );
        if self.cfg.learner.kind == Learner::SacLagrangian {
            info!(
                episode = s.index,
                lambda = st.variant.lambda,
                "λ of sac-lagrangian"
            );
        }
        EndedEpisode { row, wire }
    }

    /// The SAC update of the period, when one is due and learning has not stopped: a copy of
    /// the learner kept every [`FINITE_COPY_EVERY`] updates, learning stopped at the first
    /// update that is not finite.
    fn learn(&mut self) {
        let sac_cfg = &self.cfg.sac;
        let st = &mut self.state;
        let mut diverged = None;
        if self.learning_stopped.is_none()
            && st.replay.len() >= sac_cfg.learning_starts.max(1)
            && st.step % sac_cfg.train_freq as u64 == 0
        {
            for _ in 0..sac_cfg.gradient_steps {
                if self.last_finite.is_none() {
                    self.last_finite = Some((self.sac.updates(), LearnerState::capture(&self.sac)));
                }
                let stats = self
                    .sac
                    .update_from(&st.replay, sac_cfg.batch_size, &mut st.rng);
                if let Some(what) = non_finite(&stats) {
                    diverged = Some((what, st.step));
                    break;
                }
                if self.sac.updates() % FINITE_COPY_EVERY == 0 {
                    self.last_finite = Some((self.sac.updates(), LearnerState::capture(&self.sac)));
                }
            }
        }
        if let Some((what, step)) = diverged {
            self.stop_learning(what, step);
        }
    }

    /// Stops learning after a non-finite update and puts back the last finite learner.
    fn stop_learning(&mut self, what: &str, step: u64) {
        let update = self.sac.updates();
        let kept = match self.last_finite.take() {
            Some((at, copy)) => match copy.restore(&mut self.sac) {
                Ok(()) => format!("the weights of update {at} put back"),
                Err(e) => format!("the weights of update {at} could not be put back ({e})"),
            },
            None => "no earlier weights to put back".to_owned(),
        };
        let reason = format!(
            "the {what} of update {update} (step {step}) is not finite: learning stopped, {kept}; \
             the policy goes on acting under the thermal guard (check the [reward] and [sac] \
             settings)"
        );
        error!(update, step, what, "{reason}");
        self.learning_stopped = Some(reason);
    }

    /// Counts a period that overran its wall deadline (measured by the shell).
    pub fn count_deadline_overrun(&mut self) {
        self.state.counters.deadline_overruns += 1;
    }
}
