//! Checkpoints: the learner, its optimisers, the control core's whole state (replay buffer,
//! episode tracker, counters, pending decisions, …) and, in simulation, the plant, in one file written atomically (temporary file, fsync, rename, fsync
//! of the directory), so a crash at any instant leaves either the old or the new checkpoint.
//!
//! File format: `b"ASTRCKPT"`, format version (u32 LE), payload length (u64 LE), CRC-32 of the
//! payload (u32 LE), payload (bincode 2, standard config, of [`Checkpoint`]). A file that is
//! short, has another magic or version, fails its CRC or does not decode is *corrupt*: it is
//! moved aside (`<name>.corrupt-<unix time>`), reported, and the controller starts fresh.
//!
//! Every string of a checkpoint is decoded through [`borrowed`]: read in place from the
//! payload, so a length beyond the payload is refused before anything is allocated (bincode
//! allocates an owned string's claimed length before reading it). A new string field must do
//! the same; `tests/checkpoint_props.rs` finds the strings of a checkpoint and tries them.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::control::CoreState;
use crate::plant::SimPlant;
use crate::sac::adam::AdamState;
use crate::sac::{Sac, SacConfig};

/// File magic.
pub const MAGIC: &[u8; 8] = b"ASTRCKPT";
/// Version of the file layout and of [`Checkpoint`].
pub const FORMAT_VERSION: u32 = 2;
/// File name inside the checkpoint directory.
pub const FILE_NAME: &str = "controller.ckpt";
const HEADER_BYTES: usize = 8 + 4 + 8 + 4;

/// The learner's tensors as plain data.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    /// Hyper-parameters the learner was built with.
    pub config: SacConfig,
    /// Observation dimensions.
    pub obs_dim: usize,
    /// Action dimensions.
    pub act_dim: usize,
    /// Actor parameters.
    pub actor: Vec<f32>,
    /// Online critic parameters.
    pub critic: Vec<f32>,
    /// Target critic parameters.
    pub target: Vec<f32>,
    /// log α.
    pub log_alpha: f32,
    /// Actor optimiser.
    pub opt_actor: AdamState,
    /// Critic optimiser.
    pub opt_critic: AdamState,
    /// log α optimiser.
    pub opt_alpha: AdamState,
    /// Whether a supervisor decision froze the tuning.
    pub tuning_frozen: bool,
    /// Updates done.
    pub updates: u64,
}

/// Everything the controller needs to resume: the learner's tensors, the control core's state
/// whole ([`CoreState`]: nothing of it can be forgotten here), and in simulation the plant.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Checkpoint {
    /// The learner.
    pub learner: LearnerState,
    /// The control core: replay buffer, episode tracker, metrics, counters, α intake, pending
    /// decisions, the running episode's reward sum, step count, random stream.
    pub core: CoreState,
    /// The simulated plant as JSON (None on hardware). JSON rather than bincode because the
    /// plant's configuration uses internally tagged enums, which bincode cannot decode;
    /// serde_json's `float_roundtrip` keeps every f64 bit-exact.
    #[serde(deserialize_with = "borrowed::option_string")]
    pub plant_json: Option<String>,
    /// Seed of the run (libtorch's generator is re-seeded from it and the step).
    pub seed: u64,
}

/// Strings read in place from the payload, then copied: with bincode a length beyond the
/// payload is then an error before any allocation (an owned `String` is allocated at its
/// claimed length first, and a claim of 2⁶³ bytes aborts the process). For `deserialize_with`.
pub(crate) mod borrowed {
    use std::collections::BTreeMap;

    use serde::{Deserialize, Deserializer};

    /// An optional string.
    pub fn option_string<'de, D: Deserializer<'de>>(d: D) -> Result<Option<String>, D::Error> {
        Option::<&str>::deserialize(d).map(|s| s.map(str::to_owned))
    }

    /// A map keyed by strings.
    pub fn string_map<'de, D, V>(d: D) -> Result<BTreeMap<String, V>, D::Error>
    where
        D: Deserializer<'de>,
        V: Deserialize<'de>,
    {
        let map = BTreeMap::<&str, V>::deserialize(d)?;
        Ok(map.into_iter().map(|(k, v)| (k.to_owned(), v)).collect())
    }
}

/// The same fields as [`Checkpoint`], the core borrowed, so that saving does not copy the
/// replay buffer; it encodes to exactly the bytes a [`Checkpoint`] decodes from.
#[derive(Debug, Serialize)]
pub struct CheckpointRef<'a> {
    /// See [`Checkpoint::learner`].
    pub learner: LearnerState,
    /// See [`Checkpoint::core`].
    pub core: &'a CoreState,
    /// See [`Checkpoint::plant_json`].
    pub plant_json: Option<String>,
    /// See [`Checkpoint::seed`].
    pub seed: u64,
}

/// Counters that survive restarts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CountersState {
    /// Deadline overruns.
    pub deadline_overruns: u64,
    /// α decisions accepted.
    pub alpha_accepted: u64,
    /// α decisions rejected.
    pub alpha_rejected: u64,
    /// Thermal violations.
    pub violations: u64,
    /// Guard trips.
    pub guard_trips: u64,
    /// Summaries published.
    pub summaries_published: u64,
}

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Filesystem failure, with the path.
    #[error("checkpoint {path}: {source}")]
    Io {
        /// File or directory.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
    /// Serialisation failed (a bug).
    #[error("cannot encode the checkpoint: {0}")]
    Encode(String),
    /// The file is not a valid checkpoint.
    #[error("checkpoint {path} is corrupt: {reason}")]
    Corrupt {
        /// File.
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The file is valid but made for other shapes.
    #[error("checkpoint {path} does not fit this controller: {reason}")]
    Mismatch {
        /// File.
        path: PathBuf,
        /// What differs.
        reason: String,
    },
}

fn io(path: &Path) -> impl FnOnce(std::io::Error) -> CheckpointError + '_ {
    move |source| CheckpointError::Io {
        path: path.to_path_buf(),
        source,
    }
}

impl LearnerState {
    /// Takes the learner's state.
    pub fn capture(sac: &Sac) -> Self {
        let (obs_dim, act_dim) = sac.dims();
        Self {
            config: sac.config().clone(),
            obs_dim,
            act_dim,
            actor: sac.actor.params.to_vec(),
            critic: sac.critic.params.to_vec(),
            target: sac.critic.target.to_vec(),
            log_alpha: sac.log_alpha.double_value(&[0]) as f32,
            opt_actor: sac.opt_actor.state(),
            opt_critic: sac.opt_critic.state(),
            opt_alpha: sac.opt_alpha.state(),
            tuning_frozen: sac.tuning_frozen(),
            updates: sac.updates(),
        }
    }

    /// Writes the state into `sac`, which must have the same shapes.
    pub fn restore(&self, sac: &mut Sac) -> Result<(), String> {
        if sac.dims() != (self.obs_dim, self.act_dim) {
            return Err(format!(
                "checkpoint is for obs {} / act {}, the controller has {:?}",
                self.obs_dim,
                self.act_dim,
                sac.dims()
            ));
        }
        let e = |what: &str, err: crate::sac::flat::LengthMismatch| format!("{what}: {err}");
        sac.actor
            .params
            .load(&self.actor)
            .map_err(|x| e("actor", x))?;
        sac.critic
            .params
            .load(&self.critic)
            .map_err(|x| e("critic", x))?;
        sac.critic
            .target
            .load(&self.target)
            .map_err(|x| e("target critic", x))?;
        crate::sac::flat::copy_into(&mut sac.log_alpha, &[self.log_alpha])
            .map_err(|x| e("log α", x))?;
        sac.opt_actor
            .load(&self.opt_actor)
            .map_err(|x| e("actor optimiser", x))?;
        sac.opt_critic
            .load(&self.opt_critic)
            .map_err(|x| e("critic optimiser", x))?;
        sac.opt_alpha
            .load(&self.opt_alpha)
            .map_err(|x| e("α optimiser", x))?;
        sac.restore_flags(self.tuning_frozen, self.updates);
        Ok(())
    }
}

/// The plant's state for [`Checkpoint::plant_json`].
pub fn plant_to_json(plant: &SimPlant) -> Result<String, CheckpointError> {
    serde_json::to_string(plant).map_err(|e| CheckpointError::Encode(e.to_string()))
}

/// The plant back from [`Checkpoint::plant_json`].
pub fn plant_from_json(json: &str, path: &Path) -> Result<SimPlant, CheckpointError> {
    serde_json::from_str(json).map_err(|e| CheckpointError::Mismatch {
        path: path.to_path_buf(),
        reason: format!("simulated plant state: {e}"),
    })
}

/// Encodes with header and CRC.
pub fn encode(ckpt: &CheckpointRef<'_>) -> Result<Vec<u8>, CheckpointError> {
    let payload = bincode::serde::encode_to_vec(ckpt, bincode::config::standard())
        .map_err(|e| CheckpointError::Encode(e.to_string()))?;
    let mut out = Vec::with_capacity(HEADER_BYTES + payload.len());
    out.extend_from_slice(MAGIC);
    out.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(&payload).to_le_bytes());
    out.extend_from_slice(&payload);
    Ok(out)
}

/// Decodes and checks a file's bytes.
pub fn decode(bytes: &[u8], path: &Path) -> Result<Checkpoint, CheckpointError> {
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    if bytes.len() < HEADER_BYTES {
        return Err(corrupt(format!(
            "{} bytes, shorter than the header",
            bytes.len()
        )));
    }
    if &bytes[..8] != MAGIC {
        return Err(corrupt("not an ASTREA checkpoint (bad magic)".into()));
    }
    let word = |r: std::ops::Range<usize>| -> [u8; 4] { bytes[r].try_into().unwrap_or([0; 4]) };
    let version = u32::from_le_bytes(word(8..12));
    if version != FORMAT_VERSION {
        return Err(corrupt(format!(
            "format version {version}, this build reads {FORMAT_VERSION}"
        )));
    }
    let len = u64::from_le_bytes(bytes[12..20].try_into().unwrap_or([0; 8])) as usize;
    let crc = u32::from_le_bytes(word(20..24));
    let payload = &bytes[HEADER_BYTES..];
    if payload.len() != len {
        return Err(corrupt(format!(
            "payload is {} bytes, header says {len} (truncated?)",
            payload.len()
        )));
    }
    if crc32fast::hash(payload) != crc {
        return Err(corrupt("CRC mismatch".into()));
    }
    let (ckpt, used) =
        bincode::serde::decode_from_slice::<Checkpoint, _>(payload, bincode::config::standard())
            .map_err(|e| corrupt(format!("does not decode: {e}")))?;
    if used != payload.len() {
        return Err(corrupt("trailing bytes after the checkpoint".into()));
    }
    Ok(ckpt)
}

/// The checkpoint file in `dir`.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join(FILE_NAME)
}

/// Writes `ckpt` to `dir` atomically.
pub fn save(dir: &Path, ckpt: &CheckpointRef<'_>) -> Result<PathBuf, CheckpointError> {
    fs::create_dir_all(dir).map_err(io(dir))?;
    let bytes = encode(ckpt)?;
    let path = path_in(dir);
    let tmp = dir.join(format!("{FILE_NAME}.tmp"));
    {
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(&bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    fs::rename(&tmp, &path).map_err(io(&path))?;
    File::open(dir)
        .and_then(|d| d.sync_all())
        .map_err(io(dir))?;
    Ok(path)
}

/// What [`load`] found.
#[derive(Debug)]
pub enum Loaded {
    /// No checkpoint: start fresh.
    None,
    /// A valid checkpoint.
    Found(Box<Checkpoint>),
    /// A corrupt one, moved to the given path: start fresh.
    SetAside {
        /// Where the bad file went.
        moved_to: PathBuf,
        /// Why it was rejected.
        error: CheckpointError,
    },
}

/// Reads the checkpoint in `dir`; a corrupt file is renamed aside, never loaded.
pub fn load(dir: &Path) -> Result<Loaded, CheckpointError> {
    let path = path_in(dir);
    let bytes = match fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Loaded::None),
        Err(e) => return Err(io(&path)(e)),
    };
    match decode(&bytes, &path) {
        Ok(c) => Ok(Loaded::Found(Box::new(c))),
        Err(error) => {
            let stamp = std::time::SystemTime::now()
                .duration_since(std::time::UNIX_EPOCH)
                .map_or(0, |d| d.as_secs());
            let moved_to = dir.join(format!("{FILE_NAME}.corrupt-{stamp}"));
            fs::rename(&path, &moved_to).map_err(io(&path))?;
            Ok(Loaded::SetAside { moved_to, error })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::alpha_intake::AlphaIntake;
    use crate::plant::{EpisodeConfig, EpisodeTracker, RunMetrics, Scenario, SimConfig};
    use crate::sac::{AlphaMode, Batch, ReplayBuffer};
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

    fn checkpoint(sac: &Sac) -> Checkpoint {
        // Built as an owned value, saved through its borrowed form.
        let mut replay = ReplayBuffer::new(10, 3, 2);
        replay.push(&[1., 2., 3.], &[0.5, -0.5], 1.0, &[2., 3., 4.], true, false);
        let mut intake = AlphaIntake::new(0.01, 1.0, Some(900.0));
        let d = ipc_types::AlphaDecision::new(ipc_types::AlphaTool::Moderate, 0.3, 7, 10.0);
        intake.offer(&d, 7000.0).unwrap();
        Checkpoint {
            learner: LearnerState::capture(sac),
            core: CoreState {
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
            },
            plant_json: Some(
                plant_to_json(&SimPlant::new(SimConfig::preset(Scenario::Iss), 5).unwrap())
                    .unwrap(),
            ),
            seed: 5,
        }
    }

    fn borrowed(c: &Checkpoint) -> CheckpointRef<'_> {
        CheckpointRef {
            learner: c.learner.clone(),
            core: &c.core,
            plant_json: c.plant_json.clone(),
            seed: c.seed,
        }
    }

    #[test]
    fn round_trip_restores_bit_identical_tensors() {
        let dir = tempfile::tempdir().unwrap();
        let sac = small_sac();
        let ckpt = checkpoint(&sac);
        save(dir.path(), &borrowed(&ckpt)).unwrap();
        let back = match load(dir.path()).unwrap() {
            Loaded::Found(back) => back,
            other => panic!("checkpoint not loaded: {other:?}"),
        };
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
        // The core's state comes back whole.
        assert_eq!(back.core, ckpt.core);
        assert_eq!(back.core.intake.last_applied_window(), Some(7));
        // The same action for the same observation and the same plant state.
        assert_eq!(
            fresh.act(&[0.1, 0.2, 0.3], true),
            sac.act(&[0.1, 0.2, 0.3], true)
        );
        let plant = plant_from_json(back.plant_json.as_deref().unwrap(), Path::new("x")).unwrap();
        assert_eq!(plant_to_json(&plant).unwrap(), ckpt.plant_json.unwrap());
    }

    #[test]
    fn truncated_or_flipped_checkpoints_are_set_aside() {
        let sac = small_sac();
        let bytes = encode(&borrowed(&checkpoint(&sac))).unwrap();
        for (name, bad) in [
            ("truncated", bytes[..bytes.len() / 2].to_vec()),
            ("flipped", {
                let mut b = bytes.clone();
                let i = b.len() - 10;
                b[i] ^= 0x40;
                b
            }),
            ("garbage", b"hello".to_vec()),
        ] {
            let dir = tempfile::tempdir().unwrap();
            std::fs::write(path_in(dir.path()), &bad).unwrap();
            match load(dir.path()).unwrap() {
                Loaded::SetAside { moved_to, error } => {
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
        assert!(state.restore(&mut other).unwrap_err().contains("obs 3"));
    }
}
