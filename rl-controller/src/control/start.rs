//! How a run starts: the plant and the core, fresh or from the checkpoint in the checkpoint
//! directory ([`start`]); and, for `--check-config`, what that start would do with the
//! checkpoint, found without changing anything ([`check_checkpoint`]): resume it, or set it
//! aside and start fresh (corrupt, another format, or made for other shapes, such as another
//! `[sac] hidden` or another number of cores).

use std::fmt;
use std::path::PathBuf;

use anyhow::Context;
use tracing::{info, warn};

use super::learner::{Learner, LearnerSetup};
use super::machine::{ControllerCore, CoreConfig, PlantShape};
use super::pacing;
use super::run::{ControlConfig, PlantSpec};
use crate::checkpoint::{self, Checkpoint, Inspected, Loaded, SegmentRef};
use crate::plant::{EpisodeConfig, Plant, SimPlant, SysfsPlant};

/// Opening the plant for a run (the machine put in the safe state), or probing it for a check
/// (nothing written).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Use {
    Run,
    Check,
}

/// Builds the plant, from a checkpoint's snapshot when there is one.
fn make_plant(
    spec: &PlantSpec,
    seed: u64,
    resumed: Option<SimPlant>,
    purpose: Use,
) -> anyhow::Result<Box<dyn Plant>> {
    Ok(match spec {
        PlantSpec::Sim(cfg) => match resumed {
            Some(p) => Box::new(p),
            None => Box::new(
                SimPlant::new((**cfg).clone(), seed).context("building the simulated plant")?,
            ),
        },
        PlantSpec::Sysfs(cfg) if purpose == Use::Check => {
            Box::new(SysfsPlant::probe(cfg.clone()).context("probing the sysfs plant")?)
        }
        PlantSpec::Sysfs(cfg) => {
            Box::new(SysfsPlant::open(cfg.clone()).context("opening the sysfs plant")?)
        }
    })
}

/// The learner of `cfg` for `plant`; `residual-pid` needs a simulated plant (the PID's power
/// table comes from its configuration).
fn learner_setup(cfg: &ControlConfig, plant: &dyn Plant) -> anyhow::Result<LearnerSetup> {
    let kind = cfg.file.procedure.learner;
    let pid_plant = plant.as_sim().map(|s| Box::new(s.config().clone()));
    if kind == Learner::ResidualPid && pid_plant.is_none() {
        anyhow::bail!("--learner residual-pid needs the simulated plant (--plant sim)");
    }
    Ok(LearnerSetup {
        kind,
        cfg: cfg.file.learner.clone(),
        pid_plant: pid_plant.filter(|_| kind == Learner::ResidualPid),
    })
}

/// The plant and the core, fresh or from the checkpoint in `cfg.checkpoint_dir`, and the
/// segments that checkpoint names, for a loop paced at `speed_factor`. A corrupt checkpoint is
/// set aside with its segments and the run starts fresh; so is one made for other shapes.
pub(super) fn start(
    cfg: &ControlConfig,
    spec: &PlantSpec,
    speed_factor: f64,
) -> anyhow::Result<(Box<dyn Plant>, ControllerCore, Vec<SegmentRef>)> {
    let mut resumed = None;
    if let Some(dir) = &cfg.checkpoint_dir {
        match checkpoint::load(dir)? {
            Loaded::None => info!(dir = %dir.display(), "no checkpoint: fresh start"),
            Loaded::Found { ckpt, replay_loss } => {
                if let Some(loss) = replay_loss {
                    warn!(
                        reason = loss,
                        kept = ckpt.core.replay.len(),
                        "replay transitions lost with a bad segment: resuming with the rest"
                    );
                }
                resumed = Some(ckpt);
            }
            Loaded::SetAside { moved_to, error } => warn!(
                error = %error,
                moved_to = %moved_to.display(),
                "corrupt checkpoint set aside: fresh start"
            ),
        }
    }
    let (plant, core_cfg, shape) =
        plant_and_core(cfg, spec, speed_factor, resumed.as_deref(), Use::Run)?;
    let (core, durable) = resume_or_fresh(cfg, core_cfg, shape, resumed)?;
    Ok((plant, core, durable))
}

/// The plant (from `resumed`'s snapshot when it has one), the core's configuration and the
/// plant's shape.
fn plant_and_core(
    cfg: &ControlConfig,
    spec: &PlantSpec,
    speed_factor: f64,
    resumed: Option<&Checkpoint>,
    purpose: Use,
) -> anyhow::Result<(Box<dyn Plant>, CoreConfig, PlantShape)> {
    let resumed_plant = match (resumed, spec) {
        (Some(c), PlantSpec::Sim(_)) => match &c.plant_json {
            Some(j) => Some(checkpoint::plant_from_json(
                j,
                &PathBuf::from("checkpoint"),
            )?),
            None => None,
        },
        _ => None,
    };
    let plant = make_plant(spec, cfg.seed, resumed_plant, purpose)?;
    let shape = PlantShape::of(plant.as_ref());
    let core_cfg = CoreConfig {
        mode: cfg.mode,
        seed: cfg.seed,
        sac: cfg.file.sac.clone(),
        reward: cfg.file.reward.clone(),
        action: cfg.file.action.clone(),
        episode: plant.as_sim().map_or_else(
            || cfg.file.procedure.plant().episode(EpisodeConfig::default()),
            |s| s.config().episode.clone(),
        ),
        timing: cfg.timing,
        speed_factor,
        alpha: cfg.file.procedure.alpha,
        learner: learner_setup(cfg, plant.as_ref())?,
        levers: cfg.file.procedure.lever_set(),
        schedules: cfg.file.procedure.schedule.clone(),
    };
    Ok((plant, core_cfg, shape))
}

/// The core resumed from `resumed` where it fits this controller's shapes, with the segments
/// its checkpoint names; else a fresh core, the checkpoint set aside whole.
fn resume_or_fresh(
    cfg: &ControlConfig,
    core_cfg: CoreConfig,
    shape: PlantShape,
    resumed: Option<Box<Checkpoint>>,
) -> anyhow::Result<(ControllerCore, Vec<SegmentRef>)> {
    let Some(c) = resumed else {
        return Ok((ControllerCore::new(core_cfg, shape), Vec::new()));
    };
    match ControllerCore::resume(core_cfg.clone(), shape.clone(), &c.learner, c.core) {
        Ok(core) => {
            info!(
                step = core.step(),
                updates = core.sac().updates(),
                alpha = core.sac().alpha(),
                "resumed from checkpoint"
            );
            Ok((core, c.segments))
        }
        Err(e) => {
            // Kept whole, beside the fresh run's checkpoints (a controller of its shapes
            // resumes it once it is moved back).
            let moved_to = match &cfg.checkpoint_dir {
                Some(dir) => checkpoint::set_aside_checkpoint(dir)?.display().to_string(),
                None => String::new(),
            };
            warn!(
                reason = %e,
                moved_to,
                "checkpoint does not fit this controller: fresh start"
            );
            Ok((ControllerCore::new(core_cfg, shape), Vec::new()))
        }
    }
}

/// What a start would do with the checkpoint directory's checkpoint.
#[derive(Debug, Clone, PartialEq)]
pub enum CheckpointVerdict {
    /// No checkpoint there: the run starts fresh.
    None,
    /// The run resumes it.
    Resumes {
        /// The control step it resumes at.
        step: u64,
        /// SAC updates made so far.
        updates: u64,
        /// α at the checkpoint.
        alpha: f64,
        /// Transitions the replay buffer resumes with.
        replay: usize,
        /// Why some transitions would be lost (a segment missing or corrupt).
        replay_loss: Option<String>,
        /// The step at which `--hours` ends the run (`None`: it runs until stopped).
        last_step: Option<u64>,
    },
    /// The run sets it aside whole (head and segments, see
    /// [`checkpoint::set_aside_checkpoint`]) and starts fresh, for this reason.
    SetAside(String),
}

impl CheckpointVerdict {
    /// Whether the run would resume at or past the step `--hours` ends it at: no step to make.
    pub fn makes_no_step(&self) -> bool {
        matches!(self, Self::Resumes { step, last_step: Some(last), .. } if last <= step)
    }
}

impl fmt::Display for CheckpointVerdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Self::None => f.write_str("none, the run starts fresh"),
            Self::Resumes {
                step,
                updates,
                alpha,
                replay,
                replay_loss,
                last_step,
            } => {
                write!(
                    f,
                    "resumes at step {step} ({updates} updates, alpha {alpha:.4}, {replay} \
                     transitions in the replay buffer)"
                )?;
                if let Some(why) = replay_loss {
                    write!(f, "; some transitions are lost: {why}")?;
                }
                match last_step {
                    Some(last) if self.makes_no_step() => write!(
                        f,
                        "; --hours ends the run at step {last}, so it would make no step \
                         (--hours is the mission's length from step 0: give a longer one to go \
                         on)"
                    ),
                    _ => Ok(()),
                }
            }
            Self::SetAside(why) => write!(
                f,
                "will NOT be resumed: the run sets it aside whole and starts fresh ({why}); \
                 to keep its learning, start the controller with the settings it was made \
                 with"
            ),
        }
    }
}

/// What [`start`] would do with the checkpoint in `cfg.checkpoint_dir`, found as it would find
/// it (the same plant, learner and shapes) with nothing changed: no file moved, the machine not
/// written (its sysfs files probed, not opened). `None` without a checkpoint directory.
pub fn check_checkpoint(
    cfg: &ControlConfig,
    spec: &PlantSpec,
) -> anyhow::Result<Option<CheckpointVerdict>> {
    let Some(dir) = &cfg.checkpoint_dir else {
        return Ok(None);
    };
    let (ckpt, replay_loss) = match checkpoint::inspect(dir)? {
        Inspected::None => return Ok(Some(CheckpointVerdict::None)),
        Inspected::Corrupt(e) => return Ok(Some(CheckpointVerdict::SetAside(e.to_string()))),
        Inspected::Found {
            ckpt, replay_loss, ..
        } => (ckpt, replay_loss),
    };
    let factor = pacing::speed_factor(matches!(spec, PlantSpec::Sysfs(_)), cfg.speed);
    let (_plant, core_cfg, shape) = plant_and_core(cfg, spec, factor, Some(&ckpt), Use::Check)?;
    let ckpt = *ckpt;
    Ok(Some(
        match ControllerCore::resume(core_cfg, shape, &ckpt.learner, ckpt.core) {
            Ok(core) => CheckpointVerdict::Resumes {
                step: core.step(),
                updates: core.sac().updates(),
                alpha: core.sac().alpha(),
                replay: core.state().replay.len(),
                replay_loss,
                last_step: cfg.max_steps,
            },
            Err(e) => CheckpointVerdict::SetAside(format!(
                "it does not fit this controller, made for other shapes: {e}"
            )),
        },
    ))
}
