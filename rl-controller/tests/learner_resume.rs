//! Each learner (`sac`, `sac-lagrangian`, `residual-pid`) resumes from a checkpoint file to the
//! same next settings and state as the core that went on. One test in its own process: the
//! policy samples from libtorch's global generator, which tests on other threads would move.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use rl_controller::checkpoint::{self, LearnerState, Loaded, Snapshot};
use rl_controller::control::learner::{Learner, LearnerConfig, LearnerSetup, LearnerVariantState};
use rl_controller::control::machine::{
    Actuation, ControllerCore, CoreConfig, PeriodEnd, PeriodStart, PlantShape,
};
use rl_controller::control::{AlphaSemantics, AlphaTiming, LatencyModel};
use rl_controller::plant::{
    ActionMap, EpisodeConfig, Plant, RewardConfig, Scenario, SimConfig, SimPlant,
};
use rl_controller::sac::{AlphaMode, SacConfig};

fn config(kind: Learner) -> CoreConfig {
    CoreConfig {
        mode: AlphaMode::Auto,
        seed: 3,
        sac: SacConfig {
            hidden: vec![16, 16],
            batch_size: 8,
            learning_starts: 20,
            buffer_size: 2000,
            ..SacConfig::default()
        },
        reward: RewardConfig::default(),
        action: ActionMap::default(),
        episode: EpisodeConfig {
            step_cap: 40,
            ..EpisodeConfig::default()
        },
        timing: AlphaTiming {
            latency: LatencyModel::Fixed(5.0),
            window_s: None,
        },
        speed_factor: f64::INFINITY,
        alpha: AlphaSemantics::Freeze,
        levers: ipc_types::LeverSet::ALL,
        schedules: Vec::new(),
        learner: LearnerSetup {
            kind,
            cfg: LearnerConfig {
                lambda_init: 0.5,
                lambda_every_steps: 7,
                ..LearnerConfig::default()
            },
            pid_plant: Some(Box::new(SimConfig::preset(Scenario::Iss))),
        },
    }
}

/// One period as the shell runs it, without ports.
fn period(core: &mut ControllerCore, plant: &mut SimPlant, temps: &mut Vec<f64>) {
    let begin = core.begin_period(&PeriodStart {
        now_s: plant.mission_time_s(),
        temps_c: temps,
        settings: plant.settings(),
    });
    match &begin.actuation {
        Actuation::Safe => plant.enter_safe_state().unwrap(),
        Actuation::Apply(s) => plant.apply(s).unwrap(),
    }
    plant.step().unwrap();
    *temps = plant.read_sensors_c().unwrap();
    core.end_period(&PeriodEnd {
        time_s: plant.mission_time_s(),
        temps_c: temps,
        settings: plant.settings(),
    });
}

/// Runs `kind` into an episode, checkpoints it to a file, resumes from the file, and checks
/// the next three periods' settings and the state after them against the core that went on
/// (libtorch's generator re-seeded as a resumed core re-seeds it).
fn resumes_to_the_same_next_settings(kind: Learner) {
    let cfg = config(kind);
    let mut p = SimPlant::new(SimConfig::preset(Scenario::Iss), 11).unwrap();
    let mut core = ControllerCore::new(cfg.clone(), PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    while core.step() < 75 || !core.state().tracker.is_running() {
        period(&mut core, &mut p, &mut temps);
    }
    if kind != Learner::Sac {
        assert_ne!(core.state().variant, LearnerVariantState::default());
    }
    let dir = tempfile::tempdir().unwrap();
    let snap = Snapshot::take(
        LearnerState::capture(core.sac()),
        core.state(),
        &[],
        Some(checkpoint::plant_to_json(&p).unwrap()),
        cfg.seed,
    );
    checkpoint::save(dir.path(), &snap).unwrap();
    let Loaded::Found { ckpt: c, .. } = checkpoint::load(dir.path()).unwrap() else {
        panic!("no checkpoint");
    };
    let mut p2 = checkpoint::plant_from_json(c.plant_json.as_deref().unwrap(), dir.path()).unwrap();
    let mut resumed =
        ControllerCore::resume(cfg.clone(), PlantShape::of(&p2), &c.learner, c.core).unwrap();
    assert_eq!(
        resumed.state(),
        core.state(),
        "{kind}: the checkpoint is the state"
    );
    let mut temps2 = temps.clone();
    let mut got = Vec::new();
    for _ in 0..3 {
        period(&mut resumed, &mut p2, &mut temps2);
        got.push(p2.settings().to_vec());
    }
    tch::manual_seed((cfg.seed ^ core.step().wrapping_mul(0x9e37_79b9)) as i64);
    let mut want = Vec::new();
    for _ in 0..3 {
        period(&mut core, &mut p, &mut temps);
        want.push(p.settings().to_vec());
    }
    assert_eq!(got, want, "{kind}: the next settings");
    assert_eq!(
        resumed.state(),
        core.state(),
        "{kind}: the state after them"
    );
}

#[test]
fn each_learner_resumes_from_a_checkpoint_to_the_same_next_settings() {
    for kind in [Learner::Sac, Learner::SacLagrangian, Learner::ResidualPid] {
        resumes_to_the_same_next_settings(kind);
    }
}
