use super::*;
use crate::alpha_intake::AlphaIntake;
use crate::plant::{EpisodeConfig, EpisodeTracker, RunMetrics, Scenario, SimConfig};
use crate::sac::{AlphaMode, Batch};
use tch::{Device, Kind, Tensor};

fn small_sac() -> Sac {
    let cfg = SacConfig {
        hidden: vec![8],
        batch_size: 4,
        ..SacConfig::default()
    };
    let mut sac = Sac::new(&cfg, 3, 2, AlphaMode::Supervised);
    let o = (Kind::Float, Device::Cpu);
    let b = Batch {
        obs: Tensor::randn([4, 3], o),
        act: Tensor::rand([4, 2], o),
        reward: Tensor::randn([4, 1], o),
        next_obs: Tensor::randn([4, 3], o),
        terminated: Tensor::zeros([4, 1], o),
    };
    for _ in 0..3 {
        sac.update(&b);
    }
    sac.set_alpha(0.3);
    sac
}

/// Pushes `n` distinct transitions.
fn push(replay: &mut ReplayBuffer, n: usize) {
    for _ in 0..n {
        let k = replay.pushed() as f32;
        replay.push(
            &[k, 2., 3.],
            &[0.5, -0.5],
            k,
            &[2., 3., k],
            k as u64 % 7 == 0,
            false,
        );
    }
}

fn core_state(capacity: usize, transitions: usize) -> CoreState {
    let mut replay = ReplayBuffer::new(capacity, 3, 2);
    push(&mut replay, transitions);
    let mut intake = AlphaIntake::new(0.01, 1.0, Some(900.0));
    let d = ipc_types::LeverDecision::new(ipc_types::LeverTool::Moderate, 0.3, 7, 10.0);
    intake.offer(&d, 7000.0, ipc_types::LeverSet::ALL).unwrap();
    CoreState {
        step: 42,
        replay,
        tracker: EpisodeTracker::new(EpisodeConfig::default(), 57.0),
        metrics: RunMetrics::new(),
        counters: CountersState {
            alpha_accepted: 3,
            ..CountersState::default()
        },
        intake,
        pending: Default::default(),
        answered: [7].into(),
        expected: [7, 8].into(),
        episode_reward: -12.5,
        prev_peak_c: Some(50.25),
        worst_period_ms: 3.5,
        rng: rand::SeedableRng::seed_from_u64(9),
        variant: Default::default(),
        // A lever moved (and a violation remembered), so the round trip carries the levers'
        // state after a default learner options' state.
        levers: crate::control::levers::LeverState {
            safety_weight: Some(0.6),
            violations_s: vec![100.0],
            ..Default::default()
        },
    }
}

fn plant_json() -> String {
    plant_to_json(&SimPlant::new(SimConfig::preset(Scenario::Iss), 5).unwrap()).unwrap()
}

fn snapshot(sac: &Sac, core: &CoreState, durable: &[SegmentRef]) -> Snapshot {
    Snapshot::take(
        LearnerState::capture(sac),
        core,
        durable,
        Some(plant_json()),
        5,
    )
}

fn found(dir: &Path) -> (Checkpoint, Option<String>) {
    match load(dir).unwrap() {
        Loaded::Found { ckpt, replay_loss } => (*ckpt, replay_loss),
        other => panic!("checkpoint not loaded: {other:?}"),
    }
}

fn segment_files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir.join(SEGMENT_DIR))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn round_trip_restores_bit_identical_tensors_and_the_whole_core() {
    let dir = tempfile::tempdir().unwrap();
    let sac = small_sac();
    let core = core_state(10, 4);
    save(dir.path(), &snapshot(&sac, &core, &[])).unwrap();
    let (back, loss) = found(dir.path());
    assert_eq!(loss, None);
    let mut fresh = Sac::new(&sac.config().clone(), 3, 2, AlphaMode::Supervised);
    back.learner.restore(&mut fresh).unwrap();
    let after = LearnerState::capture(&fresh);
    let before = LearnerState::capture(&sac);
    // Bit-identical, compared as raw bits so that even NaN payloads would count.
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&after.actor), bits(&before.actor));
    assert_eq!(bits(&after.critic), bits(&before.critic));
    assert_eq!(bits(&after.target), bits(&before.target));
    assert_eq!(bits(&after.opt_critic.v), bits(&before.opt_critic.v));
    assert_eq!(after.log_alpha.to_bits(), before.log_alpha.to_bits());
    assert_eq!(after, before);
    assert!(fresh.tuning_frozen());
    // The core's state comes back whole, transitions included.
    assert_eq!(back.core, core);
    assert_eq!(back.core.intake.last_applied_window(), Some(7));
    // The same action for the same observation and the same plant state.
    assert_eq!(
        fresh.act(&[0.1, 0.2, 0.3], true),
        sac.act(&[0.1, 0.2, 0.3], true)
    );
    let plant = plant_from_json(back.plant_json.as_deref().unwrap(), Path::new("x")).unwrap();
    assert_eq!(plant_to_json(&plant).unwrap(), plant_json());
}

#[test]
fn each_checkpoint_writes_only_the_new_transitions_and_drops_what_the_ring_overwrote() {
    let dir = tempfile::tempdir().unwrap();
    let sac = small_sac();
    let mut core = core_state(10, 4);
    let mut writer = Writer::new(dir.path().to_path_buf(), Vec::new());
    let first = writer.write_now(&snapshot(&sac, &core, &[])).unwrap();
    assert_eq!(
        segment_files(dir.path()),
        [SegmentRef::file_name(&first.segments[0])]
    );
    let mut sizes = Vec::new();
    for (n, live) in [(3, 2), (3, 3), (3, 4), (3, 4)] {
        push(&mut core.replay, n);
        let snap = snapshot(&sac, &core, writer.durable());
        assert_eq!(
            snap.new_run.len(),
            n,
            "only the transitions since the last checkpoint"
        );
        writer.start(snap).unwrap();
        let w = writer.finish().unwrap().unwrap();
        sizes.push(w.bytes);
        assert_eq!(w.segments.len(), live, "{:?}", w.segments);
        assert_eq!(
            segment_files(dir.path()).len(),
            live,
            "dead segments removed"
        );
        let (back, loss) = found(dir.path());
        assert_eq!(loss, None);
        assert_eq!(back.core.replay, core.replay);
    }
    // 4 + 12 transitions through a ring of 10: numbers 6..16 stored; the segment 0..4 is gone.
    assert_eq!(core.replay.oldest(), 6);
    assert!(
        !segment_files(dir.path())
            .iter()
            .any(|f| f.starts_with(&format!("{:020}-", 0)))
    );
    // The same cost each time, but for the head's list of segments (a few bytes each).
    let spread = sizes.iter().max().unwrap() - sizes.iter().min().unwrap();
    assert!(spread < 64, "cost changed with the ring: {sizes:?}");
    // Nothing pushed: the head alone.
    let w = writer
        .write_now(&snapshot(&sac, &core, writer.durable().to_vec().as_slice()))
        .unwrap();
    assert!(w.bytes < sizes[0], "{} against {}", w.bytes, sizes[0]);
}

#[test]
fn a_crash_between_the_steps_of_a_write_leaves_the_last_complete_checkpoint() {
    let dir = tempfile::tempdir().unwrap();
    let sac = small_sac();
    let mut core = core_state(6, 4);
    let mut writer = Writer::new(dir.path().to_path_buf(), Vec::new());
    writer.write_now(&snapshot(&sac, &core, &[])).unwrap();
    let committed = core.clone();
    push(&mut core.replay, 5);
    core.step = 50;
    let snap = snapshot(&sac, &core, writer.durable());
    // What a write leaves behind when killed after each of its steps, before the head's rename:
    // a half-written segment, a whole segment not yet named, a half-written head.
    let seg = SegmentRef {
        first: snap.new_run.first,
        end: snap.new_run.end(),
        bytes: 0,
        crc: 0,
    };
    let seg_path = dir.path().join(SEGMENT_DIR).join(seg.file_name());
    let seg_bytes = encode_segment(&snap.new_run).unwrap();
    let head_tmp = dir.path().join(format!("{FILE_NAME}.tmp"));
    let stages: [(&str, &dyn Fn()); 3] = [
        ("segment half written", &|| {
            let mut tmp = seg_path.clone().into_os_string();
            tmp.push(".tmp");
            fs::write(tmp, &seg_bytes[..seg_bytes.len() / 2]).unwrap();
        }),
        ("segment written, head not", &|| {
            fs::write(&seg_path, &seg_bytes).unwrap()
        }),
        ("head half written", &|| {
            fs::write(&head_tmp, b"ASTRCKPT\x03").unwrap()
        }),
    ];
    for (stage, act) in stages {
        act();
        let (back, loss) = found(dir.path());
        assert_eq!(loss, None, "{stage}");
        assert_eq!(
            back.core, committed,
            "{stage}: not the last complete checkpoint"
        );
    }
    // The write done over those leftovers commits and cleans up.
    writer.write_now(&snap).unwrap();
    let (back, _) = found(dir.path());
    assert_eq!(back.core, core);
    assert!(
        segment_files(dir.path())
            .iter()
            .all(|f| f.ends_with(".seg"))
    );
}

#[test]
fn a_bad_segment_costs_its_transitions_not_the_learner() {
    for damage in ["missing", "flipped", "another segment's bytes"] {
        let dir = tempfile::tempdir().unwrap();
        let sac = small_sac();
        let mut core = core_state(20, 4);
        let mut writer = Writer::new(dir.path().to_path_buf(), Vec::new());
        writer.write_now(&snapshot(&sac, &core, &[])).unwrap();
        push(&mut core.replay, 5);
        let w = writer
            .write_now(&snapshot(&sac, &core, writer.durable().to_vec().as_slice()))
            .unwrap();
        let [old, new] = w.segments[..] else {
            panic!("{:?}", w.segments)
        };
        let old_path = dir.path().join(SEGMENT_DIR).join(old.file_name());
        match damage {
            "missing" => fs::remove_file(&old_path).unwrap(),
            "flipped" => {
                let mut b = fs::read(&old_path).unwrap();
                let i = b.len() - 3;
                b[i] ^= 1;
                fs::write(&old_path, b).unwrap();
            }
            _ => fs::copy(
                dir.path().join(SEGMENT_DIR).join(new.file_name()),
                &old_path,
            )
            .map(|_| ())
            .unwrap(),
        }
        let (back, loss) = found(dir.path());
        let loss = loss.unwrap_or_else(|| panic!("{damage}: no loss reported"));
        assert!(loss.contains(&old.file_name()), "{damage}: {loss}");
        if damage == "flipped" {
            // Its size is right: the message says what is wrong (regression: "N bytes, not the
            // N-byte segment").
            assert!(
                loss.contains("its CRC is not the one the head names"),
                "{loss}"
            );
        }
        assert_eq!(back.learner, LearnerState::capture(&sac), "{damage}");
        assert_eq!(back.core.step, core.step, "{damage}");
        // The intact segment's transitions are kept, in order; the next checkpoint writes all.
        assert_eq!(back.core.replay.len(), 5, "{damage}");
        assert_eq!(
            back.core.replay.transitions_since(0).reward,
            [4., 5., 6., 7., 8.]
        );
        assert!(back.segments.is_empty(), "{damage}");
        if damage != "missing" {
            assert!(!old_path.exists(), "{damage}: the bad file is set aside");
        }
    }
}

#[test]
fn truncated_or_flipped_heads_are_set_aside() {
    let sac = small_sac();
    let core = core_state(10, 4);
    let learner = LearnerState::capture(&sac);
    let bytes = encode(&CheckpointRef {
        learner: &learner,
        core: &core,
        replay: core.replay.position(),
        segments: &[],
        plant_json: None,
        seed: 1,
    })
    .unwrap();
    for (name, bad) in [
        ("truncated", bytes[..bytes.len() / 2].to_vec()),
        ("flipped", {
            let mut b = bytes.clone();
            let i = b.len() - 10;
            b[i] ^= 0x40;
            b
        }),
        ("garbage", b"hello".to_vec()),
        ("version 2", {
            let mut b = bytes.clone();
            b[8] = 2;
            b
        }),
    ] {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(path_in(dir.path()), &bad).unwrap();
        // A segment the head may name goes aside with it, as it was.
        std::fs::create_dir_all(dir.path().join(SEGMENT_DIR)).unwrap();
        std::fs::write(dir.path().join(SEGMENT_DIR).join("0-4.seg"), b"seg").unwrap();
        // What an earlier start set aside is not replaced (one for each of the next seconds,
        // so that the set-aside below meets one whenever it runs).
        let now = unix_stamp();
        let earlier: Vec<PathBuf> = (now..now + 3)
            .map(|t| dir.path().join(format!("controller.ckpt.corrupt-{t}")))
            .collect();
        for e in &earlier {
            std::fs::write(e, b"earlier").unwrap();
        }
        match load(dir.path()).unwrap() {
            Loaded::SetAside { moved_to, error } => {
                for e in &earlier {
                    assert_eq!(std::fs::read(e).unwrap(), b"earlier", "{name}");
                }
                let head = moved_to.file_name().unwrap().to_string_lossy().into_owned();
                assert!(head.ends_with(".1"), "{name}: {head}");
                // The segments went under the same suffix: the pair is found again.
                let suffix = head.strip_prefix("controller.ckpt.").unwrap();
                let pair = dir.path().join(format!("replay.{suffix}"));
                assert_eq!(
                    std::fs::read(pair.join("0-4.seg")).unwrap(),
                    b"seg",
                    "{name}"
                );
                assert!(
                    !dir.path().join(SEGMENT_DIR).exists(),
                    "{name}: segments left"
                );
                assert!(moved_to.exists(), "{name}: not kept aside");
                assert!(!path_in(dir.path()).exists(), "{name}: still in place");
                assert!(
                    matches!(error, CheckpointError::Corrupt { .. }),
                    "{name}: {error}"
                );
                assert_eq!(
                    std::fs::read(&moved_to).unwrap(),
                    bad,
                    "{name}: content changed"
                );
            }
            other => panic!("{name}: loaded {other:?}"),
        }
    }
}

#[test]
fn no_checkpoint_means_a_fresh_start() {
    let dir = tempfile::tempdir().unwrap();
    assert!(matches!(load(dir.path()).unwrap(), Loaded::None));
}

#[test]
fn restoring_into_other_shapes_is_refused() {
    let sac = small_sac();
    let state = LearnerState::capture(&sac);
    let mut other = Sac::new(&sac.config().clone(), 4, 2, AlphaMode::Auto);
    let err = state.restore(&mut other).unwrap_err();
    assert!(
        matches!(
            err,
            RestoreError::Shape {
                controller: (4, 2),
                ..
            }
        ),
        "{err:?}"
    );
    assert!(err.to_string().contains("obs 3"), "{err}");
}
