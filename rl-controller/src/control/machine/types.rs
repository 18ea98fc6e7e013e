//! The core's inputs, outputs, configuration and state.

use std::collections::BTreeSet;

use ipc_types::EpisodeSummary as WireSummary;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::alpha_intake::AlphaIntake;
use crate::checkpoint::CountersState;
use crate::control::config::{AlphaSemantics, AlphaTiming};
use crate::control::learner::{LearnerSetup, LearnerVariantState};
use crate::control::levers::LeverState;
use crate::control::pending::PendingQueue;
use crate::control::record::{AlphaRow, EpisodeRow};
use crate::plant::{
    ActionMap, CoreSetting, EpisodeConfig, EpisodeTracker, Plant, RewardConfig, RunMetrics,
};
use crate::sac::{AlphaMode, ReplayBuffer, SacConfig};

/// What the core needs to know of the plant, read once at start.
#[derive(Debug, Clone, PartialEq)]
pub struct PlantShape {
    /// Managed cores.
    pub n_cores: usize,
    /// Temperature sensors.
    pub n_sensors: usize,
    /// Operating points, kHz, ascending.
    pub opp_table_khz: Vec<u32>,
    /// Thermal limit, °C.
    pub limit_c: f64,
    /// Control period, s.
    pub period_s: f64,
}

impl PlantShape {
    /// The shape of `plant`.
    pub fn of(plant: &dyn Plant) -> Self {
        Self {
            n_cores: plant.num_managed_cores(),
            n_sensors: plant.num_sensors(),
            opp_table_khz: plant.opp_table_khz().to_vec(),
            limit_c: plant.limit_c(),
            period_s: plant.control_period_s(),
        }
    }
}

/// The core's settings (the parts of the configuration that shape its behaviour).
#[derive(Debug, Clone)]
pub struct CoreConfig {
    /// α mode.
    pub mode: AlphaMode,
    /// Seed of libtorch and of the random stream (warm-up actions, replay sampling).
    pub seed: u64,
    /// SAC hyper-parameters.
    pub sac: SacConfig,
    /// Reward shaping.
    pub reward: RewardConfig,
    /// Policy output → core settings.
    pub action: ActionMap,
    /// Episode rules.
    pub episode: EpisodeConfig,
    /// Latency model and the supervisor's window.
    pub timing: AlphaTiming,
    /// Simulated seconds per wall second: 1 on hardware, `f64::INFINITY` at `--speed max`.
    pub speed_factor: f64,
    /// What an accepted α does (or that α is fixed).
    pub alpha: AlphaSemantics,
    /// The learner (plain SAC by default) and its settings.
    pub learner: LearnerSetup,
    /// The levers a supervisor may move (α always; the target cost rate only with
    /// `sac-lagrangian`).
    pub levers: ipc_types::LeverSet,
    /// The levers moved by schedule (`[[procedure.schedule]]`, checked; auto mode only).
    pub schedules: Vec<child_args::LeverSchedule>,
}

/// Everything that changes from one period to the next, besides the learner's tensors. It is
/// what a checkpoint stores (with [`crate::checkpoint::LearnerState`]), whole.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CoreState {
    /// Control periods done.
    pub step: u64,
    /// Transitions. Not in the serialised form: a checkpoint stores the ring's position in its
    /// head and the transitions as segment files written as they arrive
    /// ([`crate::checkpoint`]), so a checkpoint's cost follows what changed.
    #[serde(skip)]
    pub replay: ReplayBuffer,
    /// Episode bookkeeping.
    pub tracker: EpisodeTracker,
    /// Run metrics so far.
    pub metrics: RunMetrics,
    /// Monotonic counters.
    pub counters: CountersState,
    /// α checks and the last window applied.
    pub intake: AlphaIntake,
    /// Accepted decisions waiting for their mission time.
    pub pending: PendingQueue,
    /// Windows some decision arrived for (accepted or not).
    pub answered: BTreeSet<u64>,
    /// Windows an episode summary was published in, whose decision may be awaited.
    pub expected: BTreeSet<u64>,
    /// Sum of the rewards of the episode running now.
    pub episode_reward: f64,
    /// Peak of the previous period's reading, °C (None before the first period).
    pub prev_peak_c: Option<f64>,
    /// Longest period so far, ms of wall time.
    pub worst_period_ms: f32,
    /// Warm-up actions and replay sampling.
    pub rng: ChaCha8Rng,
    /// The learner options' state (the PID's inputs, λ). Not in this serialised form: a
    /// checkpoint's head stores it after the rest, only when it is not the default, so that
    /// heads written before it existed still load ([`crate::checkpoint`]).
    #[serde(skip)]
    pub variant: LearnerVariantState,
    /// The levers other than α as moved (and the violations schedules read). Not in this
    /// serialised form either: stored after the learner options' state, only when not the
    /// default.
    #[serde(skip)]
    pub levers: LeverState,
}

impl CoreState {
    /// A copy of everything but the replay buffer's transitions (an empty ring in their
    /// place): what a checkpoint's head stores, taken without copying the ring.
    pub fn without_transitions(&self) -> CoreState {
        let CoreState {
            step,
            replay: _,
            tracker,
            metrics,
            counters,
            intake,
            pending,
            answered,
            expected,
            episode_reward,
            prev_peak_c,
            worst_period_ms,
            rng,
            variant,
            levers,
        } = self;
        CoreState {
            step: *step,
            replay: ReplayBuffer::default(),
            tracker: tracker.clone(),
            metrics: metrics.clone(),
            counters: *counters,
            intake: intake.clone(),
            pending: pending.clone(),
            answered: answered.clone(),
            expected: expected.clone(),
            episode_reward: *episode_reward,
            prev_peak_c: *prev_peak_c,
            worst_period_ms: *worst_period_ms,
            rng: rng.clone(),
            variant: variant.clone(),
            levers: levers.clone(),
        }
    }
}

/// What the shell hands the core at the start of a period.
#[derive(Debug, Clone, Copy)]
pub struct PeriodStart<'a> {
    /// Mission time now, s.
    pub now_s: f64,
    /// The latest sensor readings, °C.
    pub temps_c: &'a [f64],
    /// The settings in force.
    pub settings: &'a [CoreSetting],
}

/// What the plant must do this period.
#[derive(Debug, Clone, PartialEq)]
pub enum Actuation {
    /// Every managed core to the safe state (guard or cool-down).
    Safe,
    /// These settings, one per managed core (the policy's action).
    Apply(Vec<CoreSetting>),
}

/// What [`ControllerCore::begin_period`] decided.
#[derive(Debug, Clone)]
pub struct Begin {
    /// What the plant must do.
    pub actuation: Actuation,
    /// The decisions applied at the start of this period, as record rows.
    pub applied: Vec<AlphaRow>,
    /// Whether the hard guard fired.
    pub guard: bool,
}

/// What the shell read after the plant advanced.
#[derive(Debug, Clone, Copy)]
pub struct PeriodEnd<'a> {
    /// Mission time at the end of the period, s.
    pub time_s: f64,
    /// Sensor readings, °C.
    pub temps_c: &'a [f64],
    /// The settings in force during the period.
    pub settings: &'a [CoreSetting],
}

/// An episode that ended this period.
#[derive(Debug, Clone)]
pub struct EndedEpisode {
    /// Its record row.
    pub row: EpisodeRow,
    /// Its summary for the supervisor.
    pub wire: WireSummary,
}

/// What [`ControllerCore::offer`] did with a decision.
#[derive(Debug, Clone)]
pub enum Offer {
    /// Auto mode: decisions are ignored.
    Ignored,
    /// Checked and queued for its mission time.
    Queued,
    /// Refused; the row says why.
    Rejected(AlphaRow),
}
