//! Writing a checkpoint: the [`Snapshot`] taken on the control thread, the write procedure
//! ([`save`]), and the [`Writer`] that runs it on its own thread.

use std::fs::{self, File};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::thread::JoinHandle;

use super::{
    CheckpointError, CheckpointRef, LearnerState, SEGMENT_DIR, SegmentRef, encode, encode_segment,
    io, path_in,
};
use crate::control::CoreState;
use crate::sac::{ReplayPosition, Transitions};

/// What a checkpoint is written from: copies, so that the control loop goes on meanwhile.
#[derive(Debug, Clone)]
pub struct Snapshot {
    /// The learner's tensors.
    pub learner: LearnerState,
    /// The core's state, an empty ring in place of the transitions.
    pub core: CoreState,
    /// Where the ring stands.
    pub replay: ReplayPosition,
    /// Segments already durable that still hold stored transitions.
    pub kept: Vec<SegmentRef>,
    /// The transitions after the kept segments' last (none if nothing was pushed since).
    pub new_run: Transitions,
    /// The simulated plant (None on hardware).
    pub plant_json: Option<String>,
    /// The run's seed.
    pub seed: u64,
}

impl Snapshot {
    /// Copies what a checkpoint of `core` needs beyond the segments in `durable` (those of the
    /// last checkpoint written; empty for the first, which then holds the whole ring).
    pub fn take(
        learner: LearnerState,
        core: &CoreState,
        durable: &[SegmentRef],
        plant_json: Option<String>,
        seed: u64,
    ) -> Snapshot {
        let ring = &core.replay;
        let oldest = ring.oldest();
        let kept: Vec<SegmentRef> = durable.iter().filter(|s| s.end > oldest).copied().collect();
        let from = kept.last().map_or(0, |s| s.end);
        Snapshot {
            learner,
            core: core.without_transitions(),
            replay: ring.position(),
            kept,
            new_run: ring.transitions_since(from),
            plant_json,
            seed,
        }
    }
}

/// A checkpoint written.
#[derive(Debug, Clone, PartialEq)]
pub struct Written {
    /// The head.
    pub path: PathBuf,
    /// Control steps done at the snapshot.
    pub step: u64,
    /// The segments the head names.
    pub segments: Vec<SegmentRef>,
    /// Bytes written: the head and the new segment.
    pub bytes: u64,
}

/// Writes `bytes` to `path` through a temporary file: written, fsynced, renamed. The caller
/// fsyncs the directory.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), CheckpointError> {
    let mut tmp = path.as_os_str().to_owned();
    tmp.push(".tmp");
    let tmp = PathBuf::from(tmp);
    {
        let mut f = File::create(&tmp).map_err(io(&tmp))?;
        f.write_all(bytes).map_err(io(&tmp))?;
        f.sync_all().map_err(io(&tmp))?;
    }
    fs::rename(&tmp, path).map_err(io(path))
}

fn sync_dir(dir: &Path) -> Result<(), CheckpointError> {
    File::open(dir).and_then(|d| d.sync_all()).map_err(io(dir))
}

/// Writes the checkpoint of `snap` into `dir`: the new segment (durable first), then the head
/// (the commit), then removes the files of `replay/` the head does not name.
pub fn save(dir: &Path, snap: &Snapshot) -> Result<Written, CheckpointError> {
    let seg_dir = dir.join(SEGMENT_DIR);
    fs::create_dir_all(&seg_dir).map_err(io(&seg_dir))?;
    let mut segments = snap.kept.clone();
    let mut bytes = 0;
    if !snap.new_run.is_empty() {
        let file = encode_segment(&snap.new_run)?;
        let seg = SegmentRef {
            first: snap.new_run.first,
            end: snap.new_run.end(),
            bytes: file.len() as u64,
            crc: crc32fast::hash(&file),
        };
        write_atomic(&seg_dir.join(seg.file_name()), &file)?;
        sync_dir(&seg_dir)?;
        bytes += file.len() as u64;
        segments.push(seg);
    }
    let head = encode(&CheckpointRef {
        learner: &snap.learner,
        core: &snap.core,
        replay: snap.replay,
        segments: &segments,
        plant_json: snap.plant_json.as_deref(),
        seed: snap.seed,
    })?;
    let path = path_in(dir);
    write_atomic(&path, &head)?;
    sync_dir(dir)?;
    bytes += head.len() as u64;
    // Committed. What no head names any more goes (a failure here costs only disk space).
    let named: std::collections::BTreeSet<String> =
        segments.iter().map(SegmentRef::file_name).collect();
    if let Ok(entries) = fs::read_dir(&seg_dir) {
        for e in entries.flatten() {
            let name = e.file_name().to_string_lossy().into_owned();
            if !named.contains(&name) && !name.contains(".corrupt-") {
                let _ = fs::remove_file(e.path());
            }
        }
    }
    Ok(Written {
        path,
        step: snap.core.step,
        segments,
        bytes,
    })
}

/// Writes checkpoints on a thread of its own, one at a time, and remembers which segments
/// the last one committed (the next one writes only the transitions after them).
#[derive(Debug)]
pub struct Writer {
    dir: PathBuf,
    durable: Vec<SegmentRef>,
    in_flight: Option<JoinHandle<Result<Written, CheckpointError>>>,
}

impl Writer {
    /// A writer into `dir`, whose committed head names `durable` (empty: none, or a
    /// checkpoint whose ring must be written whole again).
    pub fn new(dir: PathBuf, durable: Vec<SegmentRef>) -> Writer {
        Writer {
            dir,
            durable,
            in_flight: None,
        }
    }

    /// The segments of the last committed checkpoint.
    pub fn durable(&self) -> &[SegmentRef] {
        &self.durable
    }

    /// Whether a write is running.
    pub fn busy(&self) -> bool {
        self.in_flight.as_ref().is_some_and(|h| !h.is_finished())
    }

    fn join(&mut self) -> Result<Option<Written>, CheckpointError> {
        let Some(h) = self.in_flight.take() else {
            return Ok(None);
        };
        let written = h.join().map_err(|_| CheckpointError::Io {
            path: self.dir.clone(),
            source: std::io::Error::other("the checkpoint thread panicked"),
        })??;
        self.durable.clone_from(&written.segments);
        Ok(Some(written))
    }

    /// The write that has finished since the last call, if one has (its error, if it failed).
    pub fn poll(&mut self) -> Result<Option<Written>, CheckpointError> {
        if self.busy() {
            return Ok(None);
        }
        self.join()
    }

    /// Starts writing `snap` on the writer's thread. `snap` must have been taken after the
    /// last write finished (from [`Writer::durable`]); [`Writer::busy`] must be false.
    pub fn start(&mut self, snap: Snapshot) -> Result<(), CheckpointError> {
        debug_assert!(self.in_flight.is_none(), "poll before starting a write");
        let dir = self.dir.clone();
        let handle = std::thread::Builder::new()
            .name("checkpoint".into())
            .spawn(move || save(&dir, &snap))
            .map_err(io(&self.dir))?;
        self.in_flight = Some(handle);
        Ok(())
    }

    /// Waits for the write in flight, if any.
    pub fn finish(&mut self) -> Result<Option<Written>, CheckpointError> {
        self.join()
    }

    /// Writes `snap` on this thread (after the write in flight): the last checkpoint of a run.
    pub fn write_now(&mut self, snap: &Snapshot) -> Result<Written, CheckpointError> {
        let written = save(&self.dir, snap)?;
        self.durable.clone_from(&written.segments);
        Ok(written)
    }
}
