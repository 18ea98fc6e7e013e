//! The core without processes: invariants 1 (never waits), 4 (guard before policy) and 8
//! (decide before learn), and the two bugs the old loop had (telemetry during the decision
//! wait; the episode's reward sum across a resume).

use super::*;
use crate::checkpoint::{self, Loaded, Snapshot};
use crate::control::{AlphaSemantics, AlphaTiming, LatencyModel};
use crate::plant::{ActionMap, EpisodeConfig, Plant, RewardConfig, Scenario, SimConfig, SimPlant};
use crate::sac::SacConfig;
use ipc_types::{LeverSet, LeverTool, MAX_SENSORS};

fn config(mode: AlphaMode, speed_factor: f64) -> CoreConfig {
    CoreConfig {
        mode,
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
            window_s: Some(60.0),
        },
        speed_factor,
        alpha: AlphaSemantics::Freeze,
        levers: ipc_types::LeverSet::ALL,
        schedules: Vec::new(),
        learner: Default::default(),
    }
}

fn plant() -> SimPlant {
    SimPlant::new(SimConfig::preset(Scenario::Iss), 11).unwrap()
}

/// One period as the shell runs it, without ports.
fn period(
    core: &mut ControllerCore,
    plant: &mut SimPlant,
    temps: &mut Vec<f64>,
) -> (Telemetry, Option<EndedEpisode>) {
    let now_s = plant.mission_time_s();
    let begin = core.begin_period(&PeriodStart {
        now_s,
        temps_c: temps,
        settings: plant.settings(),
    });
    match &begin.actuation {
        Actuation::Safe => plant.enter_safe_state().unwrap(),
        Actuation::Apply(s) => plant.apply(s).unwrap(),
    }
    plant.step().unwrap();
    *temps = plant.read_sensors_c().unwrap();
    let end = PeriodEnd {
        time_s: plant.mission_time_s(),
        temps_c: temps,
        settings: plant.settings(),
    };
    let ended = core.end_period(&end);
    (core.telemetry(&end, 1.0), ended)
}

fn hot(shape: &PlantShape) -> Vec<f64> {
    vec![shape.limit_c + 0.5; shape.n_sensors]
}

#[test]
fn the_guard_puts_the_cores_in_the_safe_state_before_the_policy_is_asked() {
    let p = plant();
    let mut core = ControllerCore::new(config(AlphaMode::Auto, 1.0), PlantShape::of(&p));
    let rng_before = core.state().rng.clone();
    let temps = hot(core.shape());
    let begin = core.begin_period(&PeriodStart {
        now_s: 0.0,
        temps_c: &temps,
        settings: p.settings(),
    });
    assert_eq!(begin.actuation, Actuation::Safe);
    assert!(begin.guard);
    assert_eq!(core.state().counters.guard_trips, 1);
    // In warm-up the policy's action is a draw from the random stream: none was drawn.
    assert_eq!(core.state().rng, rng_before);
    assert!(!core.state().tracker.is_running());
    core.end_period(&PeriodEnd {
        time_s: 1.0,
        temps_c: &temps,
        settings: p.settings(),
    });
    assert_eq!(
        core.state().replay.len(),
        0,
        "a guarded period is no transition"
    );
}

#[test]
fn the_action_is_decided_before_the_update_of_its_period() {
    let mut p = plant();
    let mut core = ControllerCore::new(config(AlphaMode::Auto, f64::INFINITY), PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    while core.sac().updates() < 3 {
        period(&mut core, &mut p, &mut temps);
    }
    // Find a period in which the policy acts (not a guard or cool-down period).
    for _ in 0..200 {
        let before = LearnerState::capture(core.sac());
        let begin = core.begin_period(&PeriodStart {
            now_s: p.mission_time_s(),
            temps_c: &temps,
            settings: p.settings(),
        });
        let after_begin = LearnerState::capture(core.sac());
        assert_eq!(
            after_begin.actor, before.actor,
            "begin_period must not learn"
        );
        assert_eq!(after_begin.updates, before.updates);
        let acted = matches!(begin.actuation, Actuation::Apply(_));
        match &begin.actuation {
            Actuation::Safe => p.enter_safe_state().unwrap(),
            Actuation::Apply(s) => p.apply(s).unwrap(),
        }
        p.step().unwrap();
        temps = p.read_sensors_c().unwrap();
        core.end_period(&PeriodEnd {
            time_s: p.mission_time_s(),
            temps_c: &temps,
            settings: p.settings(),
        });
        let after_end = LearnerState::capture(core.sac());
        assert_eq!(
            after_end.updates,
            before.updates + 1,
            "one update per period"
        );
        if acted {
            assert_ne!(
                after_end.actor, before.actor,
                "the update comes after the action"
            );
            return;
        }
    }
    panic!("the policy never acted in 200 periods");
}

#[test]
fn the_core_never_asks_to_wait_in_real_time_and_only_for_closed_windows_at_full_speed() {
    for (speed, waits) in [(1.0, false), (60.0, false), (f64::INFINITY, true)] {
        let mut p = plant();
        let mut core =
            ControllerCore::new(config(AlphaMode::Supervised, speed), PlantShape::of(&p));
        let mut temps = p.read_sensors_c().unwrap();
        let mut asked = Vec::new();
        for _ in 0..150 {
            asked.extend(core.windows_to_await(p.mission_time_s()));
            period(&mut core, &mut p, &mut temps);
        }
        assert!(core.state().counters.summaries_published > 0);
        if waits {
            assert!(
                asked.contains(&0),
                "window 0 closed at 60 s with summaries: {asked:?}"
            );
            let d = LeverDecision::new(LeverTool::Moderate, 0.3, 0, 60.0);
            assert!(matches!(core.offer(&d, p.mission_time_s()), Offer::Queued));
            assert!(core.is_answered(0));
            assert!(!core.windows_to_await(p.mission_time_s()).contains(&0));
        } else {
            assert!(
                asked.is_empty(),
                "speed {speed}: asked to wait for {asked:?}"
            );
        }
    }
}

#[test]
fn telemetry_during_the_decision_wait_carries_the_real_counters() {
    let p = plant();
    let mut core = ControllerCore::new(
        config(AlphaMode::Supervised, f64::INFINITY),
        PlantShape::of(&p),
    );
    let temps = hot(core.shape());
    for i in 0..3 {
        core.begin_period(&PeriodStart {
            now_s: f64::from(i),
            temps_c: &temps,
            settings: p.settings(),
        });
        let end = PeriodEnd {
            time_s: f64::from(i + 1),
            temps_c: &temps,
            settings: p.settings(),
        };
        core.end_period(&end);
        core.telemetry(&end, 2.5);
    }
    core.count_deadline_overrun();
    let bad = LeverDecision::new(LeverTool::Increase, 5.0, 0, 1.0);
    assert!(matches!(core.offer(&bad, 3.0), Offer::Rejected(_)));
    let t = core.waiting_telemetry();
    assert_eq!(t.step, 3);
    assert_eq!(t.mission_time_s, 3.0);
    assert_eq!(t.counters.guard_trips, 3);
    assert_eq!(t.counters.deadline_overruns, 1);
    assert_eq!(t.counters.alpha_rejected, 1);
    assert_eq!(t.worst_period_ms, 2.5);
    assert_eq!(
        t.n_sensors as usize,
        core.shape().n_sensors.min(MAX_SENSORS)
    );
    assert!(t.flags & Telemetry::FLAG_GUARD != 0);
    assert_eq!(t.sensor_temp_c[0], temps[0] as f32);
}

#[test]
fn a_resumed_episode_reward_sum_counts_the_steps_before_the_checkpoint() {
    let cfg = config(AlphaMode::Auto, f64::INFINITY);
    let mut p = plant();
    let mut core = ControllerCore::new(cfg.clone(), PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    // Run into the middle of an episode, adding up its rewards from the telemetry.
    let mut episode = None;
    let mut sum = 0.0;
    loop {
        let (t, _) = period(&mut core, &mut p, &mut temps);
        if core.state().tracker.is_running() {
            if episode != Some(t.episode) {
                episode = Some(t.episode);
                sum = 0.0;
            }
            sum += t.reward;
            if core.state().tracker.steps_in_episode() >= 10 {
                break;
            }
        }
    }
    // Checkpoint to a file, as the shell does, and resume from it with a restored plant.
    let dir = tempfile::tempdir().unwrap();
    checkpoint::save(
        dir.path(),
        &Snapshot::take(
            LearnerState::capture(core.sac()),
            core.state(),
            &[],
            Some(checkpoint::plant_to_json(&p).unwrap()),
            cfg.seed,
        ),
    )
    .unwrap();
    let saved = core.state().clone();
    drop(core);
    let Loaded::Found { ckpt: c, .. } = checkpoint::load(dir.path()).unwrap() else {
        panic!("no checkpoint");
    };
    let mut p = checkpoint::plant_from_json(c.plant_json.as_deref().unwrap(), dir.path()).unwrap();
    let mut core = ControllerCore::resume(cfg, PlantShape::of(&p), &c.learner, c.core).unwrap();
    assert_eq!(
        core.state(),
        &saved,
        "the checkpoint is the core's state, whole"
    );
    let ended = loop {
        let (t, ended) = period(&mut core, &mut p, &mut temps);
        assert_eq!(
            Some(t.episode),
            episode.map(|e| e + u64::from(ended.is_some()))
        );
        sum += t.reward;
        if let Some(e) = ended {
            break e;
        }
    };
    assert!(
        (ended.row.reward - sum).abs() < 1e-9 * sum.abs().max(1.0),
        "episode reward {} but its steps sum to {sum}",
        ended.row.reward
    );
    assert_eq!(ended.wire.reward_sum, ended.row.reward);
    assert_eq!(
        ended.wire.lever_value(Lever::CostTarget),
        None,
        "plain SAC has no target cost rate"
    );
    assert_eq!(
        ended.wire.lever_value(Lever::SafetyWeight),
        Some(core.lever_value(Lever::SafetyWeight))
    );
}

#[test]
fn a_checkpoint_for_other_shapes_is_refused() {
    let p = plant();
    let shape = PlantShape::of(&p);
    let core = ControllerCore::new(config(AlphaMode::Auto, 1.0), shape.clone());
    let learner = LearnerState::capture(core.sac());
    let state = core.state().clone();
    let mut other = shape;
    other.n_cores -= 1;
    let n = other.n_cores;
    let err = ControllerCore::resume(config(AlphaMode::Auto, 1.0), other, &learner, state)
        .err()
        .unwrap();
    assert!(
        matches!(err, ResumeError::ReplayShape { act_dim, .. } if act_dim == n),
        "{err:?}"
    );
    assert!(err.to_string().contains("replay buffer"), "{err}");
}

#[test]
fn one_decision_from_the_future_does_not_lock_the_real_ones_out() {
    let mut p = plant();
    let mut core = ControllerCore::new(
        config(AlphaMode::Supervised, f64::INFINITY),
        PlantShape::of(&p),
    );
    let mut temps = p.read_sensors_c().unwrap();
    for _ in 0..70 {
        period(&mut core, &mut p, &mut temps);
    }
    let now = p.mission_time_s();
    let rogue = LeverDecision::new(LeverTool::Increase, 0.5, 1_000_000_000, now);
    let Offer::Rejected(row) = core.offer(&rogue, now) else {
        panic!("a decision for window 10⁹ at {now} s was taken");
    };
    assert_eq!(row.status, "rejected:future_window");
    let real = LeverDecision::new(LeverTool::Increase, 0.5, 0, 60.0);
    assert!(matches!(core.offer(&real, now), Offer::Queued));
    // Due 5 s after it was asked (fixed latency): applied at the next period.
    let begin = core.begin_period(&PeriodStart {
        now_s: now,
        temps_c: &temps,
        settings: p.settings(),
    });
    assert_eq!(begin.applied.len(), 1);
    assert!(
        (core.sac().alpha() - 0.5).abs() < 1e-6,
        "{}",
        core.sac().alpha()
    );
}

/// α after a decision of 0.5 at window 0 and 60 more periods of learning, under `semantics`.
fn alpha_after_a_decision(semantics: AlphaSemantics) -> (f64, f64) {
    let mut p = plant();
    let mut cfg = config(AlphaMode::Supervised, f64::INFINITY);
    cfg.alpha = semantics;
    let mut core = ControllerCore::new(cfg, PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    for _ in 0..70 {
        period(&mut core, &mut p, &mut temps);
    }
    let now = p.mission_time_s();
    let d = LeverDecision::new(LeverTool::Increase, 0.5, 0, 60.0);
    assert!(matches!(core.offer(&d, now), Offer::Queued));
    period(&mut core, &mut p, &mut temps);
    let applied = core.sac().alpha();
    let updates = core.sac().updates();
    for _ in 0..60 {
        period(&mut core, &mut p, &mut temps);
    }
    assert!(
        core.sac().updates() > updates,
        "no learning after the decision"
    );
    (applied, core.sac().alpha())
}

#[test]
fn freeze_stops_tuning_at_a_decision_and_tune_goes_on_from_it() {
    let (applied, later) = alpha_after_a_decision(AlphaSemantics::Freeze);
    // The decision's own period ran one update with the α it set (an f32 log α).
    assert!((applied - 0.5).abs() < 1e-6, "{applied}");
    assert_eq!(later, applied, "freeze: α moved after the decision");
    let (applied, later) = alpha_after_a_decision(AlphaSemantics::Tune);
    assert!(
        (applied - 0.5).abs() < 0.01,
        "tune: the decision was not written: {applied}"
    );
    assert!(
        (later - applied).abs() > 1e-4,
        "tune: α did not move after the decision ({applied} → {later})"
    );
}

#[test]
fn a_fixed_alpha_never_moves() {
    let mut p = plant();
    let mut cfg = config(AlphaMode::Auto, f64::INFINITY);
    cfg.alpha = AlphaSemantics::Fixed(0.05);
    let mut core = ControllerCore::new(cfg.clone(), PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    for _ in 0..120 {
        period(&mut core, &mut p, &mut temps);
    }
    assert!(core.sac().updates() > 50);
    assert!(
        (core.sac().alpha() - 0.05).abs() < 1e-7,
        "{}",
        core.sac().alpha()
    );
    // The same run in auto: tuning moves α away from its start.
    let mut p = plant();
    cfg.alpha = AlphaSemantics::Freeze;
    let mut auto = ControllerCore::new(cfg, PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    for _ in 0..120 {
        period(&mut auto, &mut p, &mut temps);
    }
    assert!(
        (auto.sac().alpha() - 1.0).abs() > 1e-3,
        "{}",
        auto.sac().alpha()
    );
}

#[test]
fn the_guard_follows_the_violation_test() {
    use crate::plant::ViolationTest;
    for (test, guard) in [
        (ViolationTest::AtOrAbove, true),
        (ViolationTest::Above, false),
    ] {
        let p = plant();
        let mut cfg = config(AlphaMode::Auto, 1.0);
        cfg.episode.violation = test;
        let mut core = ControllerCore::new(cfg, PlantShape::of(&p));
        // Every sensor exactly at the limit.
        let temps = vec![core.shape().limit_c; core.shape().n_sensors];
        let begin = core.begin_period(&PeriodStart {
            now_s: 0.0,
            temps_c: &temps,
            settings: p.settings(),
        });
        assert_eq!(begin.guard, guard, "{test:?}");
    }
}

#[test]
fn a_non_finite_update_stops_learning_and_puts_back_finite_weights() {
    // A NaN reward weight (the config file refuses one; here it is set in code) makes the first
    // update's critic loss NaN.
    let mut cfg = config(AlphaMode::Auto, 1.0);
    cfg.reward.survival = f64::NAN;
    let mut p = plant();
    let mut core = ControllerCore::new(cfg, PlantShape::of(&p));
    let before = LearnerState::capture(core.sac());
    let mut temps = p.read_sensors_c().unwrap();
    for _ in 0..60 {
        let (tele, _) = period(&mut core, &mut p, &mut temps);
        assert!(tele.alpha.is_finite());
    }
    let why = core
        .learning_stopped()
        .expect("learning should have stopped");
    assert!(why.contains("critic loss of update 1"), "{why}");
    assert!(why.contains("the weights of update 0 put back"), "{why}");
    // The weights are those from before the first update, all finite, and no update ran after.
    let after = LearnerState::capture(core.sac());
    assert_eq!(after.actor, before.actor);
    assert!(after.critic.iter().all(|x| x.is_finite()));
    assert_eq!(core.sac().updates(), 0);
}

#[test]
fn finite_updates_leave_learning_on() {
    let mut p = plant();
    let mut core = ControllerCore::new(config(AlphaMode::Auto, 1.0), PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    for _ in 0..60 {
        period(&mut core, &mut p, &mut temps);
    }
    assert_eq!(core.learning_stopped(), None);
    assert!(core.sac().updates() > 0);
}

fn learner_config(kind: Learner, cfg: learner::LearnerConfig) -> CoreConfig {
    CoreConfig {
        learner: learner::LearnerSetup {
            kind,
            cfg,
            pid_plant: Some(Box::new(SimConfig::preset(Scenario::Iss))),
        },
        ..config(AlphaMode::Auto, f64::INFINITY)
    }
}

#[test]
fn residual_pid_with_a_zero_bound_is_the_pid_step_for_step() {
    use crate::plant::CoreSetting;
    use crate::plant::baselines::{PolicyInput, PolicyKind};
    let cfg = learner_config(
        Learner::ResidualPid,
        learner::LearnerConfig {
            residual_bound_opps: 0.0,
            ..Default::default()
        },
    );
    let mut pid =
        crate::plant::runner::make_policy(PolicyKind::Pid, &SimConfig::preset(Scenario::Iss))
            .unwrap();
    let mut p = plant();
    let shape = PlantShape::of(&p);
    let mut core = ControllerCore::new(cfg, shape.clone());
    let mut temps = p.read_sensors_c().unwrap();
    let (mut applied, mut seen) = (0, BTreeSet::new());
    for _ in 0..600 {
        let new_episode = !core.state().tracker.is_running();
        let begin = core.begin_period(&PeriodStart {
            now_s: p.mission_time_s(),
            temps_c: &temps,
            settings: p.settings(),
        });
        match &begin.actuation {
            Actuation::Safe => p.enter_safe_state().unwrap(),
            Actuation::Apply(s) => {
                if new_episode {
                    pid.reset();
                }
                let mut want = vec![CoreSetting::SAFE; shape.n_cores];
                let input = PolicyInput {
                    temps_c: &temps,
                    limit_c: shape.limit_c,
                    num_opps: shape.opp_table_khz.len(),
                };
                pid.act(&input, &mut want);
                assert_eq!(s, &want, "step {}", core.step());
                applied += 1;
                seen.insert(want[0].opp_index);
                p.apply(s).unwrap();
            }
        }
        p.step().unwrap();
        temps = p.read_sensors_c().unwrap();
        core.end_period(&PeriodEnd {
            time_s: p.mission_time_s(),
            temps_c: &temps,
            settings: p.settings(),
        });
    }
    assert!(applied > 300, "{applied} steps acted");
    assert!(seen.len() > 1, "the PID regulated: settings {seen:?}");
}

/// Runs `core` on `p` until mission time `until_s`; the rows of the decisions and schedule
/// moves applied on the way.
fn run_until(
    core: &mut ControllerCore,
    p: &mut SimPlant,
    temps: &mut Vec<f64>,
    until_s: f64,
) -> Vec<AlphaRow> {
    let mut rows = Vec::new();
    while p.mission_time_s() < until_s {
        let now_s = p.mission_time_s();
        let begin = core.begin_period(&PeriodStart {
            now_s,
            temps_c: temps,
            settings: p.settings(),
        });
        rows.extend(begin.applied);
        match &begin.actuation {
            Actuation::Safe => p.enter_safe_state().unwrap(),
            Actuation::Apply(s) => p.apply(s).unwrap(),
        }
        p.step().unwrap();
        *temps = p.read_sensors_c().unwrap();
        core.end_period(&PeriodEnd {
            time_s: p.mission_time_s(),
            temps_c: temps,
            settings: p.settings(),
        });
    }
    rows
}

#[test]
fn each_levers_decision_is_applied_at_its_time_and_a_reset_restores_the_configured_value() {
    let mut p = plant();
    let mut cfg = config(AlphaMode::Supervised, f64::INFINITY);
    cfg.learner.kind = Learner::SacLagrangian;
    let mut core = ControllerCore::new(cfg, PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    run_until(&mut core, &mut p, &mut temps, 61.0);
    let moves = [
        (LeverTool::RaiseSafetyWeight, 0.6, Lever::SafetyWeight),
        (
            LeverTool::LowerUtilisationWeight,
            0.5,
            Lever::UtilisationWeight,
        ),
        (LeverTool::RaiseCostTarget, 0.05, Lever::CostTarget),
    ];
    for (window, (tool, value, lever)) in moves.into_iter().enumerate() {
        let now = p.mission_time_s();
        let d = LeverDecision::new(tool, value, window as u64, now);
        assert!(matches!(core.offer(&d, now), Offer::Queued), "{tool}");
        assert_ne!(
            core.lever_value(lever),
            value,
            "{tool} not before its latency"
        );
        let rows = run_until(&mut core, &mut p, &mut temps, now + 5.5);
        assert_eq!(
            core.lever_value(lever),
            value,
            "{tool} after its 5 s latency"
        );
        assert_eq!(rows.len(), 1);
        assert_eq!(
            (rows[0].lever.as_deref(), rows[0].value),
            (Some(lever.as_str()), Some(value))
        );
        run_until(&mut core, &mut p, &mut temps, 61.0 * (window as f64 + 2.0));
    }
    // The reward SAC learns from uses the moved weights: 0.1 survival + 0.5·U + 0.6·S.
    let r = core.state().levers.reward(&RewardConfig::default());
    assert_eq!((r.utilisation_weight, r.safety_weight), (0.5, 0.6));
    // The next episode's summary tells the supervisor what is in force.
    let ended = loop {
        if let (_, Some(e)) = period(&mut core, &mut p, &mut temps) {
            break e;
        }
    };
    let w = ended.wire;
    assert_eq!(
        (
            w.lever_value(Lever::CostTarget),
            w.utilisation_weight,
            w.safety_weight
        ),
        (Some(0.05), 0.5, 0.6)
    );
    let now = p.mission_time_s();
    let reset = LeverDecision::new(LeverTool::ResetSafetyWeight, 0.0, 3, now);
    assert!(matches!(core.offer(&reset, now), Offer::Queued));
    run_until(&mut core, &mut p, &mut temps, now + 5.5);
    assert_eq!(
        core.lever_value(Lever::SafetyWeight),
        RewardConfig::default().safety_weight
    );
    assert_eq!(
        core.lever_value(Lever::UtilisationWeight),
        0.5,
        "the other levers stay"
    );
}

#[test]
fn a_lever_the_controller_keeps_closed_or_a_value_out_of_bounds_is_refused_and_changes_nothing() {
    let p = plant();
    let mut cfg = config(AlphaMode::Supervised, f64::INFINITY);
    cfg.levers = LeverSet::ALPHA;
    let mut core = ControllerCore::new(cfg, PlantShape::of(&p));
    let d = LeverDecision::new(LeverTool::RaiseSafetyWeight, 0.6, 0, 0.0);
    let Offer::Rejected(row) = core.offer(&d, 0.0) else {
        panic!("a closed lever was queued");
    };
    assert_eq!(row.status, "rejected:lever_unavailable");
    assert_eq!(row.lever.as_deref(), Some("safety-weight"));
    let mut cfg = config(AlphaMode::Supervised, f64::INFINITY);
    cfg.levers = LeverSet::ALL;
    let mut core = ControllerCore::new(cfg, PlantShape::of(&p));
    for (tool, value) in [
        (LeverTool::RaiseSafetyWeight, 1.5),
        (LeverTool::LowerUtilisationWeight, 0.1),
        (LeverTool::RaiseUtilisationWeight, 0.9),
    ] {
        let d = LeverDecision::new(tool, value, 0, 0.0);
        assert!(
            matches!(core.offer(&d, 0.0), Offer::Rejected(_)),
            "{tool} {value}"
        );
    }
    assert_eq!(core.state().levers, LeverState::default());
    assert_eq!(core.state().counters.alpha_rejected, 3);
}

#[test]
fn schedules_move_their_levers_at_the_mission_times_they_name() {
    let mut p = plant();
    let mut cfg = config(AlphaMode::Auto, f64::INFINITY);
    cfg.schedules = vec![
        toml::from_str("lever = 'alpha'\npiecewise = { at_h = [0, 0.05], values = [0.3, 0.07] }")
            .unwrap(),
        toml::from_str(
            "lever = 'safety-weight'\norbit = { period_min = 2, phase_min = [0, 1], values = [0.2, 0.8] }",
        )
        .unwrap(),
    ];
    let mut core = ControllerCore::new(cfg, PlantShape::of(&p));
    let mut temps = p.read_sensors_c().unwrap();
    let first = run_until(&mut core, &mut p, &mut temps, 1.0);
    assert_eq!(
        first.len(),
        1,
        "only α differs from its schedule at first: {first:?}"
    );
    assert!(
        (core.sac().alpha() - 0.3).abs() < 1e-6,
        "α {}",
        core.sac().alpha()
    );
    assert_eq!(first[0].tool, "schedule");
    run_until(&mut core, &mut p, &mut temps, 60.0);
    assert_eq!(core.lever_value(Lever::SafetyWeight), 0.2);
    run_until(&mut core, &mut p, &mut temps, 61.0);
    assert_eq!(
        core.lever_value(Lever::SafetyWeight),
        0.8,
        "second minute of the 2-min orbit"
    );
    run_until(&mut core, &mut p, &mut temps, 121.0);
    assert_eq!(core.lever_value(Lever::SafetyWeight), 0.2, "the next orbit");
    // One move per change, not one per period (α reads back through log α in f32).
    let quiet = run_until(&mut core, &mut p, &mut temps, 170.0);
    assert!(
        quiet
            .iter()
            .filter(|r| r.lever.as_deref() == Some("alpha"))
            .count()
            == 0,
        "{quiet:?}"
    );
    let later = run_until(&mut core, &mut p, &mut temps, 181.0);
    assert!(
        (core.sac().alpha() - 0.07).abs() < 1e-6,
        "α after 3 min: {}",
        core.sac().alpha()
    );
    assert!(later.iter().any(|r| r.lever.as_deref() == Some("alpha")));
    // Automatic tuning is off under a schedule: α stays while SAC updates.
    let updates = core.sac().updates();
    run_until(&mut core, &mut p, &mut temps, 300.0);
    assert!(core.sac().updates() > updates);
    assert!((core.sac().alpha() - 0.07).abs() < 1e-6);
}
