//! Checkpoints: the learner, its optimisers, the control core's whole state and, in
//! simulation, the plant, in a directory whose cost per checkpoint follows what changed.
//!
//! Layout of a checkpoint directory:
//! - `controller.ckpt`, the *head*: learner and optimiser tensors, the core's state except the
//!   replay buffer's transitions, the ring's position ([`ReplayPosition`]), the list of replay
//!   segments it needs ([`SegmentRef`]: numbers, size, CRC), the plant, the seed. A few MB,
//!   whatever the buffer holds.
//! - `replay/<first>-<end>.seg`: consecutive transitions numbered `first..end`, written once
//!   when a checkpoint first needs them and never changed; a segment is deleted once the ring
//!   has overwritten all of it. With a checkpoint every N steps, a checkpoint writes the head
//!   and one segment of at most N transitions (≈ 400 B each at 16 cores).
//!
//! A checkpoint is written from a [`Snapshot`] (copies taken on the control thread: the tensors
//! and the transitions since the last checkpoint), off the control thread ([`Writer`]). It is
//! committed by the head's rename, after the new segment is durable; files no head refers to
//! (older segments, the leftovers of an interrupted write) are removed after. Each file is
//! written atomically (temporary file, fsync, rename, fsync of the directory), so a crash at
//! any instant leaves the old head with every segment it names, or the new one with its own.
//!
//! File format (head and segment): a magic (`b"ASTRCKPT"`, `b"ASTRRPLY"`), a format version (u32
//! LE), payload length (u64 LE), CRC-32 of the payload (u32 LE), payload (bincode 2, standard
//! config). A head that is short, has another magic or version, fails its CRC or does not
//! decode is *corrupt*: it is moved aside (`<name>.corrupt-<unix time>`) with the segments'
//! directory (`replay.corrupt-<unix time>`), reported, and the controller starts fresh; so is
//! a valid head made for other shapes, which the controller cannot resume
//! ([`set_aside_checkpoint`]). A segment that is missing or corrupt (or is not the one the head
//! names: size and CRC are in the head) costs only the transitions it held: the bad file is
//! moved aside, the learner resumes with the transitions that are intact, and the next
//! checkpoint writes the whole ring again.
//!
//! Every string of a head is decoded through [`borrowed`]: read in place from the payload, so
//! a length beyond the payload is refused before anything is allocated (bincode allocates an
//! owned string's claimed length before reading it). A new string field must do the same;
//! `tests/checkpoint_props.rs` finds the strings of a checkpoint and tries them.

mod writer;

pub use writer::{Snapshot, Writer, Written, save};

use std::fs;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use crate::control::CoreState;
use crate::control::learner::LearnerVariantState;
use crate::control::levers::LeverState;
use crate::plant::SimPlant;
use crate::sac::adam::AdamState;
use crate::sac::flat::LengthMismatch;
use crate::sac::{ReplayBuffer, ReplayPosition, Sac, SacConfig, Transitions};

/// Magic of the head.
pub const MAGIC: &[u8; 8] = b"ASTRCKPT";
/// Version of the head's layout and of [`Checkpoint`] (3: the replay buffer in segments).
pub const FORMAT_VERSION: u32 = 3;
/// Magic of a replay segment.
pub const SEGMENT_MAGIC: &[u8; 8] = b"ASTRRPLY";
/// Version of a segment's layout ([`Transitions`]).
pub const SEGMENT_VERSION: u32 = 1;
/// The head's file name inside the checkpoint directory.
pub const FILE_NAME: &str = "controller.ckpt";
/// The segments' directory inside the checkpoint directory.
pub const SEGMENT_DIR: &str = "replay";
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

/// A replay segment as the head names it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct SegmentRef {
    /// Number of its first transition.
    pub first: u64,
    /// Number after its last.
    pub end: u64,
    /// Size of the file.
    pub bytes: u64,
    /// CRC-32 of the whole file.
    pub crc: u32,
}

impl SegmentRef {
    /// The file's name in [`SEGMENT_DIR`].
    pub fn file_name(&self) -> String {
        format!("{:020}-{:020}.seg", self.first, self.end)
    }
}

/// Everything the controller needs to resume: the learner's tensors, the control core's state
/// whole ([`CoreState`]: nothing of it can be forgotten here), and in simulation the plant.
/// What [`decode`] returns is the head alone (an empty ring in `core.replay`); [`load`] puts
/// the transitions back from the segments.
#[derive(Debug, Clone, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct Checkpoint {
    pub learner: LearnerState,
    /// The control core: replay buffer, episode tracker, metrics, counters, α intake, pending
    /// decisions, the running episode's reward sum, step count, random stream.
    pub core: CoreState,
    /// Where the ring stands.
    pub replay: ReplayPosition,
    /// The segments that hold the ring's transitions, oldest first.
    pub segments: Vec<SegmentRef>,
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

/// The same fields as [`Checkpoint`], borrowed; it encodes to exactly the bytes a
/// [`Checkpoint`] decodes from.
#[derive(Debug, Serialize)]
pub struct CheckpointRef<'a> {
    /// See [`Checkpoint::learner`].
    pub learner: &'a LearnerState,
    /// See [`Checkpoint::core`] (its transitions are not encoded).
    pub core: &'a CoreState,
    /// See [`Checkpoint::replay`].
    pub replay: ReplayPosition,
    /// See [`Checkpoint::segments`].
    pub segments: &'a [SegmentRef],
    /// See [`Checkpoint::plant_json`].
    pub plant_json: Option<&'a str>,
    /// See [`Checkpoint::seed`].
    pub seed: u64,
}

/// Counters that survive restarts.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
#[expect(missing_docs)]
pub struct CountersState {
    pub deadline_overruns: u64,
    /// α decisions accepted.
    pub alpha_accepted: u64,
    /// α decisions rejected.
    pub alpha_rejected: u64,
    /// Thermal violations.
    pub violations: u64,
    pub guard_trips: u64,
    pub summaries_published: u64,
}

/// Why a checkpoint could not be written or read.
#[derive(Debug, thiserror::Error)]
pub enum CheckpointError {
    /// Filesystem failure, with the path.
    #[error("checkpoint {path}: {source}")]
    #[expect(missing_docs)]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// Serialisation failed (a bug).
    #[error("cannot encode the checkpoint: {0}")]
    Encode(String),
    /// The file is not a valid checkpoint.
    #[error("checkpoint {path} is corrupt: {reason}")]
    #[expect(missing_docs)]
    Corrupt {
        path: PathBuf,
        /// What is wrong.
        reason: String,
    },
    /// The file is valid but made for other shapes.
    #[error("checkpoint {path} does not fit this controller: {reason}")]
    #[expect(missing_docs)]
    Mismatch {
        path: PathBuf,
        /// What differs.
        reason: String,
    },
}

/// Why [`LearnerState::restore`] refused a learner's state: it was taken from networks of other
/// shapes. Resume with the plant and the `[sac]` widths the checkpoint was made with, or start
/// fresh.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum RestoreError {
    /// The learner's observation or action width is not the controller's.
    #[error("checkpoint is for obs {obs_dim} / act {act_dim}, the controller has {controller:?}")]
    Shape {
        /// The checkpoint's observation width.
        obs_dim: usize,
        /// The checkpoint's action width.
        act_dim: usize,
        /// The controller's (observation, action) widths.
        controller: (usize, usize),
    },
    /// A parameter or optimiser buffer has another length (other hidden-layer widths).
    #[error("{what}: {mismatch}")]
    Length {
        /// Which buffer: `actor`, `critic`, `target critic`, `log α` or an optimiser.
        what: &'static str,
        /// The lengths.
        mismatch: LengthMismatch,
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
    pub fn restore(&self, sac: &mut Sac) -> Result<(), RestoreError> {
        if sac.dims() != (self.obs_dim, self.act_dim) {
            return Err(RestoreError::Shape {
                obs_dim: self.obs_dim,
                act_dim: self.act_dim,
                controller: sac.dims(),
            });
        }
        let e =
            |what: &'static str, mismatch: LengthMismatch| RestoreError::Length { what, mismatch };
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

/// `payload` behind a header: magic, version, length, CRC.
fn frame(magic: &[u8; 8], version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_BYTES + payload.len());
    out.extend_from_slice(magic);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The payload of a framed file, checked: header, version, length, CRC.
fn unframe<'a>(
    bytes: &'a [u8],
    magic: &[u8; 8],
    version_expected: u32,
    what: &str,
    path: &Path,
) -> Result<&'a [u8], CheckpointError> {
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
    if &bytes[..8] != magic {
        return Err(corrupt(format!("not an ASTREA {what} (bad magic)")));
    }
    let word = |r: std::ops::Range<usize>| -> [u8; 4] { bytes[r].try_into().unwrap_or([0; 4]) };
    let version = u32::from_le_bytes(word(8..12));
    if version != version_expected {
        return Err(corrupt(format!(
            "{what} format version {version}, this build reads {version_expected} (a \
             checkpoint of another build resumes only with a build of its version)"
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
    Ok(payload)
}

/// Decodes a whole payload as `T`.
fn decode_payload<'de, T: Deserialize<'de>>(
    payload: &'de [u8],
    path: &Path,
) -> Result<T, CheckpointError> {
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        reason,
    };
    let (value, used) =
        bincode::serde::borrow_decode_from_slice::<T, _>(payload, bincode::config::standard())
            .map_err(|e| corrupt(format!("does not decode: {e}")))?;
    if used != payload.len() {
        return Err(corrupt("trailing bytes after the checkpoint".into()));
    }
    Ok(value)
}

fn encode_payload<T: Serialize>(value: &T) -> Result<Vec<u8>, CheckpointError> {
    bincode::serde::encode_to_vec(value, bincode::config::standard())
        .map_err(|e| CheckpointError::Encode(e.to_string()))
}

/// Encodes a head with header and CRC: the [`CheckpointRef`], then the learner options' state
/// ([`CoreState::variant`]) when it or the levers' state is not the default, then the levers'
/// state ([`CoreState::levers`]) when it is not the default (plain SAC's heads are as they
/// were).
pub fn encode(ckpt: &CheckpointRef<'_>) -> Result<Vec<u8>, CheckpointError> {
    let mut payload = encode_payload(ckpt)?;
    let levers = ckpt.core.levers != LeverState::default();
    if levers || ckpt.core.variant != LearnerVariantState::default() {
        payload.extend(encode_payload(&ckpt.core.variant)?);
    }
    if levers {
        payload.extend(encode_payload(&ckpt.core.levers)?);
    }
    Ok(frame(MAGIC, FORMAT_VERSION, &payload))
}

/// Decodes and checks a head's bytes (the ring in `core.replay` is empty). The learner
/// options' state and the levers' state after the rest are read when present; a head without
/// them (plain SAC's, or one written before they existed) gets the defaults.
pub fn decode(bytes: &[u8], path: &Path) -> Result<Checkpoint, CheckpointError> {
    let payload = unframe(bytes, MAGIC, FORMAT_VERSION, "checkpoint", path)?;
    let (mut ckpt, used) = bincode::serde::borrow_decode_from_slice::<Checkpoint, _>(
        payload,
        bincode::config::standard(),
    )
    .map_err(|e| CheckpointError::Corrupt {
        path: path.to_path_buf(),
        reason: format!("does not decode: {e}"),
    })?;
    if used < payload.len() {
        let rest = &payload[used..];
        let (variant, used) =
            bincode::serde::borrow_decode_from_slice(rest, bincode::config::standard()).map_err(
                |e| CheckpointError::Corrupt {
                    path: path.to_path_buf(),
                    reason: format!("the learner options' state does not decode: {e}"),
                },
            )?;
        ckpt.core.variant = variant;
        if used < rest.len() {
            ckpt.core.levers = decode_payload(&rest[used..], path)?;
        }
    }
    Ok(ckpt)
}

/// Encodes a replay segment with header and CRC.
pub fn encode_segment(run: &Transitions) -> Result<Vec<u8>, CheckpointError> {
    Ok(frame(SEGMENT_MAGIC, SEGMENT_VERSION, &encode_payload(run)?))
}

/// Decodes and checks a segment's bytes (arrays that do not fit its count are corrupt).
pub fn decode_segment(bytes: &[u8], path: &Path) -> Result<Transitions, CheckpointError> {
    let run: Transitions = decode_payload(
        unframe(
            bytes,
            SEGMENT_MAGIC,
            SEGMENT_VERSION,
            "replay segment",
            path,
        )?,
        path,
    )?;
    run.check(run.obs_dim as usize, run.act_dim as usize)
        .map_err(|e| CheckpointError::Corrupt {
            path: path.to_path_buf(),
            reason: e.to_string(),
        })?;
    Ok(run)
}

/// The head's file in `dir`.
pub fn path_in(dir: &Path) -> PathBuf {
    dir.join(FILE_NAME)
}

/// What [`load`] found.
#[derive(Debug)]
pub enum Loaded {
    /// No checkpoint: start fresh.
    None,
    /// A valid checkpoint, its ring rebuilt.
    Found {
        /// The checkpoint, transitions included.
        ckpt: Box<Checkpoint>,
        /// Why some transitions could not be restored (a segment missing or corrupt: the
        /// ring holds the intact ones, `ckpt.segments` is empty so that the next checkpoint
        /// writes it whole).
        replay_loss: Option<String>,
    },
    /// A corrupt head, moved to the given path with its segments (see
    /// [`set_aside_checkpoint`]): start fresh.
    SetAside {
        /// Where the bad head went.
        moved_to: PathBuf,
        /// Why it was rejected.
        error: CheckpointError,
    },
}

fn unix_stamp() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// The first `.corrupt-<unix time>` suffix (then `.1`, `.2`, …) under which none of `paths`
/// has a set-aside copy yet, so that nothing set aside before is replaced.
fn free_suffix(paths: &[&Path]) -> String {
    let base = format!("corrupt-{}", unix_stamp());
    let taken = |suffix: &str| paths.iter().any(|p| aside(p, suffix).exists());
    std::iter::once(base.clone())
        .chain((1..).map(|k| format!("{base}.{k}")))
        .find(|s| !taken(s))
        .unwrap_or(base)
}

/// `path`'s set-aside name: `<name>.<suffix>` beside it.
fn aside(path: &Path, suffix: &str) -> PathBuf {
    let name = path
        .file_name()
        .map_or_else(Default::default, |n| n.to_string_lossy());
    path.with_file_name(format!("{name}.{suffix}"))
}

/// Moves a bad file aside as `<name>.corrupt-<unix time>` (see [`free_suffix`]).
fn set_aside(path: &Path) -> Result<PathBuf, CheckpointError> {
    let moved_to = aside(path, &free_suffix(&[path]));
    fs::rename(path, &moved_to).map_err(io(path))?;
    Ok(moved_to)
}

/// Moves a checkpoint that will not be resumed aside whole, so that the fresh run's
/// checkpoints neither replace nor delete any of it: the head as `controller.ckpt.corrupt-<t>`
/// and the segments' directory as `replay.corrupt-<t>`, under one suffix so that they stay a
/// pair (the writer removes the segments no head names from `replay/`, so segments left there
/// would go with the first new checkpoint). If the head cannot be moved, the segments are put
/// back. Returns where the head went.
pub fn set_aside_checkpoint(dir: &Path) -> Result<PathBuf, CheckpointError> {
    let (head, segments) = (path_in(dir), dir.join(SEGMENT_DIR));
    let suffix = free_suffix(&[&head, &segments]);
    let moved = segments.is_dir();
    if moved {
        fs::rename(&segments, aside(&segments, &suffix)).map_err(io(&segments))?;
    }
    let to = aside(&head, &suffix);
    if let Err(e) = fs::rename(&head, &to) {
        if moved {
            let _ = fs::rename(aside(&segments, &suffix), &segments);
        }
        return Err(io(&head)(e));
    }
    Ok(to)
}

/// Reads one segment the head names, checked against the head's size and CRC.
fn read_segment(dir: &Path, seg: &SegmentRef) -> Result<Transitions, CheckpointError> {
    let path = dir.join(SEGMENT_DIR).join(seg.file_name());
    let bytes = fs::read(&path).map_err(io(&path))?;
    let corrupt = |reason: String| CheckpointError::Corrupt {
        path: path.clone(),
        reason,
    };
    if bytes.len() as u64 != seg.bytes {
        return Err(corrupt(format!(
            "{} bytes, not the {}-byte segment the head names",
            bytes.len(),
            seg.bytes
        )));
    }
    if crc32fast::hash(&bytes) != seg.crc {
        return Err(corrupt(
            "its CRC is not the one the head names (the segment changed after it was written)"
                .to_owned(),
        ));
    }
    let run = decode_segment(&bytes, &path)?;
    if (run.first, run.end()) != (seg.first, seg.end) {
        return Err(corrupt(format!(
            "holds transitions {}..{}, the head names {}..{}",
            run.first,
            run.end(),
            seg.first,
            seg.end
        )));
    }
    Ok(run)
}

/// What [`inspect`] finds in a checkpoint directory, nothing moved: what [`load`] would do.
#[derive(Debug)]
pub enum Inspected {
    /// No checkpoint.
    None,
    /// A valid head, its ring rebuilt from the segments that are intact.
    Found {
        /// The checkpoint, transitions included.
        ckpt: Box<Checkpoint>,
        /// Why some transitions could not be restored (see [`Loaded::Found`]).
        replay_loss: Option<String>,
        /// The segment files [`load`] sets aside (present, but bad).
        bad_segments: Vec<PathBuf>,
    },
    /// A corrupt head, which [`load`] sets aside with its segments.
    Corrupt(CheckpointError),
}

/// Reads the checkpoint in `dir` as [`load`] does, changing nothing (`--check-config`).
pub fn inspect(dir: &Path) -> Result<Inspected, CheckpointError> {
    let path = path_in(dir);
    let bytes = match fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Inspected::None),
        Err(e) => return Err(io(&path)(e)),
    };
    let mut ckpt = match decode(&bytes, &path) {
        Ok(c) => c,
        Err(error) => return Ok(Inspected::Corrupt(error)),
    };
    let oldest = ckpt
        .replay
        .pushed
        .saturating_sub(ckpt.replay.capacity as u64);
    let mut runs = Vec::new();
    let mut problems = Vec::new();
    let mut bad_segments = Vec::new();
    for seg in ckpt.segments.iter().filter(|s| s.end > oldest) {
        match read_segment(dir, seg) {
            Ok(run) => runs.push(run),
            Err(e) => {
                let file = dir.join(SEGMENT_DIR).join(seg.file_name());
                if file.exists() {
                    bad_segments.push(file);
                }
                problems.push(e.to_string());
            }
        }
    }
    let rebuilt = if problems.is_empty() {
        ReplayBuffer::rebuild(&ckpt.replay, &runs).map_err(|e| problems.push(e.to_string()))
    } else {
        Err(())
    };
    let replay_loss = match rebuilt {
        Ok(r) => {
            ckpt.core.replay = r;
            None
        }
        Err(()) => {
            let p = &ckpt.replay;
            let mut r = ReplayBuffer::new(p.capacity.max(1), p.obs_dim, p.act_dim);
            r.push_runs(&runs);
            ckpt.core.replay = r;
            ckpt.segments.clear();
            Some(problems.join("; "))
        }
    };
    Ok(Inspected::Found {
        ckpt: Box::new(ckpt),
        replay_loss,
        bad_segments,
    })
}

/// Reads the checkpoint in `dir`; a corrupt head is renamed aside, never loaded; a bad
/// segment costs its transitions and is renamed aside (see the module's documentation).
pub fn load(dir: &Path) -> Result<Loaded, CheckpointError> {
    Ok(match inspect(dir)? {
        Inspected::None => Loaded::None,
        Inspected::Corrupt(error) => {
            let moved_to = set_aside_checkpoint(dir)?;
            Loaded::SetAside { moved_to, error }
        }
        Inspected::Found {
            ckpt,
            replay_loss,
            bad_segments,
        } => {
            for file in &bad_segments {
                set_aside(file)?;
            }
            Loaded::Found { ckpt, replay_loss }
        }
    })
}

#[cfg(test)]
mod tests;
