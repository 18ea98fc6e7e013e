//! Property tests of the checkpoint loader on bytes made from one real encoded checkpoint.
//! The head ([`decode`]): truncated, bit-flipped, with a header length claiming any size,
//! random bytes, random payloads behind a valid header, and the real payload edited behind a
//! valid header (CRC recomputed, so the decoder itself is exercised). A replay segment
//! ([`decode_segment`]): truncated, bit-flipped, edited. Decoding never panics, refuses with
//! [`CheckpointError::Corrupt`] (what the CRC protects is always refused), and never allocates
//! more than the input can justify: this test binary's allocator records the largest single
//! allocation of each thread, over the decoding and the ring's rebuild from the head's
//! position. What decodes can be resumed from or refused, without a panic.
//! `make test` runs 256 cases per property with a fixed seed, `make fuzz` the same properties
//! with `PROPTEST_CASES` raised.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::path::Path;
use std::sync::OnceLock;

use ipc_types::{LeverDecision, LeverTool};
use prop_inputs::Reached;
use proptest::prelude::*;
use rl_controller::checkpoint::{
    CheckpointError, CheckpointRef, FORMAT_VERSION, LearnerState, MAGIC, SEGMENT_MAGIC,
    SEGMENT_VERSION, decode, decode_segment, encode, encode_segment, plant_from_json,
    plant_to_json,
};
use rl_controller::control::machine::{CoreConfig, PlantShape};
use rl_controller::control::{
    AlphaSemantics, AlphaTiming, ControllerCore, LatencyModel, ResumeError,
};
use rl_controller::plant::{
    ActionMap, EpisodeConfig, RewardConfig, Scenario, SimConfig, observation_dim, sim::SimPlant,
};
use rl_controller::sac::{AlphaMode, ReplayBuffer, SacConfig, Transitions};

/// The system allocator, recording the largest single allocation of each thread.
struct Recording;

thread_local! {
    static LARGEST: Cell<usize> = const { Cell::new(0) };
}

fn note(size: usize) {
    let _ = LARGEST.try_with(|l| l.set(l.get().max(size)));
}

// SAFETY: every call is passed to `System` unchanged; only the sizes are recorded.
unsafe impl GlobalAlloc for Recording {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: the caller's guarantees for `alloc` are those of `System.alloc`.
        unsafe { System.alloc(layout) }
    }
    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        note(layout.size());
        // SAFETY: as for `alloc`.
        unsafe { System.alloc_zeroed(layout) }
    }
    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        note(new_size);
        // SAFETY: `ptr` came from this allocator, that is from `System`.
        unsafe { System.realloc(ptr, layout, new_size) }
    }
    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        // SAFETY: as for `realloc`.
        unsafe { System.dealloc(ptr, layout) }
    }
}

#[global_allocator]
static ALLOCATOR: Recording = Recording;

/// `decode(bytes)`, the ring rebuilt from the real segment as `load` does (an empty ring if
/// the head's position does not fit it), and the largest single allocation of the two.
fn decode_recorded(
    bytes: &[u8],
) -> (
    Result<rl_controller::checkpoint::Checkpoint, CheckpointError>,
    usize,
) {
    LARGEST.with(|l| l.set(0));
    let r = decode(bytes, Path::new("fuzz.ckpt")).map(|mut c| {
        c.core.replay =
            ReplayBuffer::rebuild(&c.replay, std::slice::from_ref(&real().1)).unwrap_or_default();
        c
    });
    (r, LARGEST.with(Cell::get))
}

/// `decode_segment(bytes)` and the largest single allocation it made.
fn decode_segment_recorded(bytes: &[u8]) -> (Result<Transitions, CheckpointError>, usize) {
    LARGEST.with(|l| l.set(0));
    let r = decode_segment(bytes, Path::new("fuzz.seg"));
    (r, LARGEST.with(Cell::get))
}

const HEADER_BYTES: usize = 8 + 4 + 8 + 4;

/// The controller's settings the checkpoint is made with (and resumed into).
fn core_config() -> (CoreConfig, PlantShape) {
    let cfg = CoreConfig {
        mode: AlphaMode::Supervised,
        seed: 5,
        sac: SacConfig {
            hidden: vec![8],
            batch_size: 4,
            buffer_size: 64,
            ..SacConfig::default()
        },
        reward: RewardConfig::default(),
        action: ActionMap::default(),
        episode: EpisodeConfig::default(),
        timing: AlphaTiming {
            latency: LatencyModel::Fixed(30.0),
            window_s: Some(900.0),
        },
        speed_factor: 1.0,
        alpha: AlphaSemantics::Freeze,
        levers: ipc_types::LeverSet::ALL,
        schedules: Vec::new(),
        learner: Default::default(),
    };
    let shape = PlantShape {
        n_cores: 2,
        n_sensors: 3,
        opp_table_khz: vec![600_000, 1_200_000],
        limit_c: 57.0,
        period_s: 1.0,
    };
    (cfg, shape)
}

/// One real checkpoint's head, encoded: a small learner, a core with transitions, an accepted
/// decision pending, a rejected one counted, windows answered and expected, and the plant.
fn real_head() -> &'static [u8] {
    &real().0
}

/// One real replay segment, encoded: the transitions of [`real_head`]'s ring.
fn real_segment() -> &'static [u8] {
    &real().2
}

/// The real head's bytes, its ring's transitions, and their segment's bytes.
fn real() -> &'static (Vec<u8>, Transitions, Vec<u8>) {
    static BYTES: OnceLock<(Vec<u8>, Transitions, Vec<u8>)> = OnceLock::new();
    BYTES.get_or_init(|| {
        let (cfg, shape) = core_config();
        let mut core = ControllerCore::new(cfg, shape.clone());
        core.offer(
            &LeverDecision::new(LeverTool::Moderate, 0.3, 1, 1000.0),
            1000.0,
        );
        core.offer(
            &LeverDecision::new(LeverTool::Increase, 0.1, 2, 1000.0),
            1000.0,
        );
        let mut state = core.state().clone();
        let obs_dim = observation_dim(shape.n_sensors, shape.n_cores);
        for i in 0..6 {
            let obs: Vec<f32> = (0..obs_dim).map(|k| (i * obs_dim + k) as f32).collect();
            state
                .replay
                .push(&obs, &[0.5, -0.5], 1.0, &obs, i == 5, false);
        }
        state.expected.extend([3, 4]);
        state.prev_peak_c = Some(50.25);
        let plant = SimPlant::new(SimConfig::preset(Scenario::Iss), 5).unwrap();
        let json = plant_to_json(&plant).unwrap();
        let run = state.replay.transitions_since(0);
        let segment = encode_segment(&run).unwrap();
        let ckpt = CheckpointRef {
            learner: &LearnerState::capture(core.sac()),
            core: &state,
            replay: state.replay.position(),
            segments: &[],
            plant_json: Some(&json),
            seed: 5,
        };
        let bytes = encode(&ckpt).unwrap();
        let back = decode(&bytes, Path::new("real")).unwrap();
        assert_eq!(
            ReplayBuffer::rebuild(&back.replay, std::slice::from_ref(&run)).unwrap(),
            state.replay
        );
        (bytes, run, segment)
    })
}

/// `payload` behind a valid head's header (its real length and CRC).
fn framed(payload: &[u8]) -> Vec<u8> {
    framed_as(MAGIC, FORMAT_VERSION, payload)
}

/// `payload` behind a valid header of this magic and version.
fn framed_as(magic: &[u8; 8], version: u32, payload: &[u8]) -> Vec<u8> {
    let mut out = Vec::with_capacity(HEADER_BYTES + payload.len());
    out.extend_from_slice(magic);
    out.extend_from_slice(&version.to_le_bytes());
    out.extend_from_slice(&(payload.len() as u64).to_le_bytes());
    out.extend_from_slice(&crc32fast::hash(payload).to_le_bytes());
    out.extend_from_slice(payload);
    out
}

/// The generators of checkpoint files.
mod files {
    use super::*;

    pub fn truncated() -> impl Strategy<Value = Vec<u8>> {
        any::<prop::sample::Index>()
            .prop_map(|i| real_head()[..i.index(real_head().len())].to_vec())
    }

    /// One or two bits flipped, or a burst of up to 32 bits changed: errors CRC-32 always
    /// detects (anywhere in the file: the header's fields are checked on their own).
    pub fn flipped() -> impl Strategy<Value = Vec<u8>> {
        let bits = real_head().len() * 8;
        let flips = prop::collection::btree_set(0..bits, 1..=2).prop_map(|at| {
            let mut b = real_head().to_vec();
            for bit in at {
                b[bit / 8] ^= 1 << (bit % 8);
            }
            b
        });
        let burst = (
            any::<prop::sample::Index>(),
            prop::collection::vec(1u8..=255, 1..=4),
        )
            .prop_map(|(at, xor)| {
                let mut b = real_head().to_vec();
                let start = at.index(b.len() - xor.len() + 1);
                for (k, x) in xor.iter().enumerate() {
                    b[start + k] ^= x;
                }
                b
            });
        prop_oneof![flips, burst]
    }

    /// The header's length field set to another size (huge, just off, random) in front of the
    /// payload, a piece of it, or nothing.
    pub fn oversized() -> impl Strategy<Value = Vec<u8>> {
        let n = (real_head().len() - HEADER_BYTES) as u64;
        let claim = prop_oneof![
            prop::sample::select(vec![
                u64::MAX,
                u64::MAX - 1,
                1 << 63,
                (1 << 63) - 1,
                1 << 40,
                1 << 32,
                u32::MAX as u64,
                n + 1,
                n - 1,
                2 * n,
                0,
            ]),
            any::<u64>(),
        ];
        (claim, any::<prop::sample::Index>(), any::<bool>()).prop_map(move |(claim, cut, whole)| {
            let mut b = real_head().to_vec();
            b[12..20].copy_from_slice(&claim.to_le_bytes());
            if !whole {
                b.truncate(HEADER_BYTES + cut.index(b.len() - HEADER_BYTES));
            }
            b
        })
    }

    /// Random bytes, alone or after the magic and version (and a random rest of header).
    pub fn random() -> impl Strategy<Value = Vec<u8>> {
        (prop::collection::vec(any::<u8>(), 0..512), 0u8..3).prop_map(|(rest, prefix)| {
            let mut b = Vec::new();
            if prefix > 0 {
                b.extend_from_slice(MAGIC);
            }
            if prefix > 1 {
                b.extend_from_slice(&FORMAT_VERSION.to_le_bytes());
            }
            b.extend_from_slice(&rest);
            b
        })
    }

    /// A random payload behind a valid header: random bytes (which never decode), or in one
    /// case of four the real payload with random bytes written over a stretch of it.
    pub fn random_payload() -> impl Strategy<Value = Vec<u8>> {
        prop_oneof![
            3 => prop::collection::vec(any::<u8>(), 0..4096),
            1 => overwritten(&real_head()[HEADER_BYTES..]),
        ]
        .prop_map(|p| framed(&p))
    }

    /// `valid` with one to 64 of its bytes in a row overwritten by random ones, its length
    /// kept: where they fall in numbers (weights, observations) the rest still decodes.
    pub fn overwritten(valid: &'static [u8]) -> impl Strategy<Value = Vec<u8>> {
        let stretch = prop::collection::vec(any::<u8>(), 1..=64);
        (any::<prop::sample::Index>(), stretch).prop_map(move |(at, new)| {
            let mut b = valid.to_vec();
            let n = new.len().min(b.len());
            let start = at.index(b.len() - n + 1);
            b[start..start + n].copy_from_slice(&new[..n]);
            b
        })
    }

    /// Lengths in bincode's varint form (a byte < 251, or 251/252/253 then 2/4/8 bytes LE).
    pub const TOKENS: &[&[u8]] = &[
        &[0],
        &[0x7f],
        &[0xfa],
        &[0xfb, 0xff, 0xff],
        &[0xfc, 0xff, 0xff, 0xff, 0x7f],
        &[0xfd, 0, 0, 0, 0, 0, 1, 0, 0],
        &[0xfd, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0x7f],
        &[0xfd, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff, 0xff],
    ];

    /// The real payload after random edits, behind a valid header (CRC recomputed).
    pub fn edited_payload() -> impl Strategy<Value = Vec<u8>> {
        let payload = real_head()[HEADER_BYTES..].to_vec();
        prop_inputs::mutated_bytes(Just(payload), TOKENS).prop_map(|p| framed(&p))
    }

    /// `n` as bincode writes a length (standard config: varint).
    pub fn varint(n: u64) -> Vec<u8> {
        match n {
            0..=250 => vec![n as u8],
            251..=0xffff => [&[251u8][..], &(n as u16).to_le_bytes()].concat(),
            0x1_0000..=0xffff_ffff => [&[252u8][..], &(n as u32).to_le_bytes()].concat(),
            _ => [&[253u8][..], &n.to_le_bytes()].concat(),
        }
    }

    /// The length bincode's varint at the start of `b` says, and how many bytes it takes.
    fn read_varint(b: &[u8]) -> Option<(u64, usize)> {
        let le = |n: usize| {
            let bytes = b.get(1..=n)?;
            Some(
                bytes
                    .iter()
                    .rev()
                    .fold(0u64, |acc, &x| (acc << 8) | u64::from(x)),
            )
        };
        match *b.first()? {
            n @ 0..=250 => Some((u64::from(n), 1)),
            251 => Some((le(2)?, 3)),
            252 => Some((le(4)?, 5)),
            253 => Some((le(8)?, 9)),
            _ => None,
        }
    }

    /// The strings of the real payload, found as bincode writes them (a varint length, then
    /// that many bytes of printable ASCII, at least 4): where their length starts, how many
    /// bytes it takes, and the string's length. Found by scanning, so a string field added to
    /// the checkpoint is found too (today: the plant's JSON, the pending decision's tool, the
    /// rejection cause).
    pub fn strings() -> &'static [(usize, usize, usize)] {
        static AT: OnceLock<Vec<(usize, usize, usize)>> = OnceLock::new();
        AT.get_or_init(|| {
            let p = &real_head()[HEADER_BYTES..];
            let printable = |b: &u8| b.is_ascii_graphic() || *b == b' ';
            let mut found = Vec::new();
            let mut at = 0;
            while at < p.len() {
                if let Some((n, width)) = read_varint(&p[at..])
                    && n >= 4
                    && let Some(text) = p.get(at + width..at + width + n as usize)
                    && text.iter().all(printable)
                {
                    found.push((at, width, n as usize));
                    at += width + n as usize;
                } else {
                    at += 1;
                }
            }
            let names = ["moderate_exploration", "tool_mismatch"];
            for name in names {
                assert!(
                    found
                        .iter()
                        .any(|&(at, w, n)| &p[at + w..at + w + n] == name.as_bytes()),
                    "{name} not found in the payload"
                );
            }
            assert!(
                found.iter().any(|&(_, _, n)| n > 1000),
                "the plant's JSON not found"
            );
            found
        })
    }

    /// The real segment cut short, or with one or two bits flipped, or edited behind a valid
    /// header (CRC recomputed; half of these [`overwritten`], the others' edits mostly
    /// change its length and are refused).
    pub fn damaged_segment() -> impl Strategy<Value = (Vec<u8>, bool)> {
        let seg = real_segment();
        let cut = any::<prop::sample::Index>()
            .prop_map(move |i| (seg[..i.index(seg.len())].to_vec(), true));
        let flip = prop::collection::btree_set(0..seg.len() * 8, 1..=2).prop_map(move |at| {
            let mut b = seg.to_vec();
            for bit in at {
                b[bit / 8] ^= 1 << (bit % 8);
            }
            (b, true)
        });
        let body = &seg[HEADER_BYTES..];
        let edited = prop_oneof![
            prop_inputs::mutated_bytes(Just(body.to_vec()), TOKENS),
            overwritten(body),
        ]
        .prop_map(|p| (framed_as(SEGMENT_MAGIC, SEGMENT_VERSION, &p), false));
        prop_oneof![cut, flip, edited]
    }

    /// The real payload with the length of one of its strings replaced by another (huge, just
    /// off, random), behind a valid header: the claim is the decoder's to refuse.
    pub fn inner_length_claims() -> impl Strategy<Value = Vec<u8>> {
        let claim = prop_oneof![
            prop::sample::select(vec![
                u64::MAX,
                1 << 63,
                (1 << 63) - 1,
                1 << 40,
                1 << 36,
                u32::MAX as u64,
                1 << 24,
            ]),
            any::<u64>(),
            0u64..100_000,
        ];
        (prop::sample::select(strings().to_vec()), claim).prop_map(|((at, width, _), claim)| {
            let payload = &real_head()[HEADER_BYTES..];
            let mut p = payload[..at].to_vec();
            p.extend_from_slice(&varint(claim));
            p.extend_from_slice(&payload[at + width..]);
            framed(&p)
        })
    }
}

/// The largest allocation `decode` may make for `bytes`: what serde preallocates at most for
/// one sequence (1 MiB) and a few times the input, whatever the file claims.
fn allowed(bytes: &[u8]) -> usize {
    (2 << 20) + 16 * bytes.len()
}

/// What a decoder (`what`) answered for `bytes`, with the largest allocation it made: what
/// it decoded (unless the input is damaged, `must_refuse`), or `None` for a refusal as corrupt
/// that gives its reason; any other error, or more memory than [`allowed`], fails the case.
fn decoded<T>(
    (r, largest): (Result<T, CheckpointError>, usize),
    bytes: &[u8],
    what: &str,
    must_refuse: bool,
) -> Result<Option<T>, TestCaseError> {
    prop_assert!(
        largest <= allowed(bytes),
        "{what} of {} bytes allocated {largest} bytes at once",
        bytes.len()
    );
    match r {
        Ok(v) => {
            prop_assert!(!must_refuse, "{what} accepted a damaged input");
            Ok(Some(v))
        }
        Err(CheckpointError::Corrupt { reason, .. }) => {
            prop_assert!(!reason.is_empty());
            Ok(None)
        }
        Err(other) => Err(TestCaseError::fail(format!("{what} gave {other:?}"))),
    }
}

/// Decoding `bytes` gives a checkpoint or a typed refusal, within [`allowed`] memory; a
/// checkpoint is resumed from, or refused with a reason. Returns the branch checked.
fn assert_typed(bytes: &[u8], must_refuse: bool) -> Result<Reached, TestCaseError> {
    let Some(ckpt) = decoded(decode_recorded(bytes), bytes, "decode", must_refuse)? else {
        return Ok(Reached::Refused);
    };
    if let Some(json) = &ckpt.plant_json {
        match plant_from_json(json, Path::new("fuzz.ckpt")) {
            Ok(_) | Err(CheckpointError::Mismatch { .. }) => {}
            Err(other) => prop_assert!(false, "plant_from_json gave {other:?}"),
        }
    }
    let (cfg, shape) = core_config();
    let _: Result<ControllerCore, ResumeError> =
        ControllerCore::resume(cfg, shape, &ckpt.learner, ckpt.core);
    Ok(Reached::Accepted)
}

/// The seed of this file's properties (unless `PROPTEST_RNG_SEED` is set).
const SEED: u64 = 0xA57_0006;

proptest! {
    #![proptest_config(prop_inputs::config(SEED))]

    #[test]
    fn a_truncated_checkpoint_is_corrupt(bytes in files::truncated()) {
        assert_typed(&bytes, true)?;
    }

    #[test]
    fn a_bit_flipped_checkpoint_is_corrupt(bytes in files::flipped()) {
        assert_typed(&bytes, true)?;
    }

    /// A length other than the payload's is refused before anything is allocated for it.
    #[test]
    fn a_header_claiming_another_length_is_corrupt(bytes in files::oversized()) {
        let n = u64::from_le_bytes(bytes[12..20].try_into().unwrap());
        let real_len = (bytes.len() - HEADER_BYTES) as u64;
        assert_typed(&bytes, n != real_len)?;
        if n != real_len {
            let (_, largest) = decode_recorded(&bytes);
            prop_assert!(largest <= 4096, "{largest} bytes allocated for a refusal");
        }
    }

    #[test]
    fn random_bytes_are_corrupt(bytes in files::random()) {
        assert_typed(&bytes, true)?;
    }

    /// A string claiming a length far above the payload is refused before it is allocated.
    #[test]
    fn a_string_claiming_another_length_is_typed(bytes in files::inner_length_claims()) {
        assert_typed(&bytes, false)?;
    }
}

/// A random payload behind a valid header decodes or is refused; each branch reached by 6%
/// of the cases at least (12% to 16% decode, all of them from [`files::overwritten`]: of
/// random bytes alone none did, in 2000 cases at each of three seeds).
#[test]
fn a_random_payload_behind_a_valid_header_is_typed() {
    let cases = files::random_payload();
    prop_inputs::run_reaching(SEED, &cases, 0.06, |bytes| assert_typed(&bytes, false));
}

/// The real payload after edits decodes or is refused; each branch reached by 2.5% of the
/// cases at least (5% to 6% decode).
#[test]
fn an_edited_payload_behind_a_valid_header_is_typed() {
    let cases = files::edited_payload();
    prop_inputs::run_reaching(SEED, &cases, 0.025, |bytes| assert_typed(&bytes, false));
}

/// A damaged segment is refused (what the CRC protects) or decodes to transitions whose
/// arrays fit their count, within the memory the input justifies; a ring is rebuilt from it
/// or refused, without a panic. Each branch reached by 6% of the cases at least (13% to 16%
/// decode; 2% before [`files::overwritten`] was mixed in).
#[test]
fn a_damaged_segment_is_typed() {
    let cases = files::damaged_segment();
    prop_inputs::run_reaching(SEED, &cases, 0.06, |(bytes, must_refuse)| {
        assert_segment_typed(&bytes, must_refuse)
    });
}

/// Decoding segment `bytes` gives transitions that fit their count or a typed refusal, within
/// [`allowed`] memory; a ring is rebuilt from the transitions or refused.
fn assert_segment_typed(bytes: &[u8], must_refuse: bool) -> Result<Reached, TestCaseError> {
    let recorded = decode_segment_recorded(bytes);
    let Some(run) = decoded(recorded, bytes, "decode_segment", must_refuse)? else {
        return Ok(Reached::Refused);
    };
    let (obs_dim, act_dim) = (run.obs_dim as usize, run.act_dim as usize);
    prop_assert!(run.check(obs_dim, act_dim).is_ok());
    let head = decode(real_head(), Path::new("real")).unwrap();
    let _ = ReplayBuffer::rebuild(&head.replay, &[run]);
    Ok(Reached::Accepted)
}

/// A regression found by `a_string_claiming_another_length_is_typed`: a checkpoint with a valid
/// header and CRC whose plant JSON (or tool name, or rejection cause) claimed 2⁶³ bytes aborted
/// the process ("memory allocation of 9223372036854775807 bytes failed": bincode allocates an
/// owned string at its claimed length before reading it), so the controller died on every
/// restart instead of setting the file aside. Strings are now read in place.
#[test]
fn a_string_claiming_2_pow_63_bytes_is_corrupt_not_an_abort() {
    let payload = &real_head()[HEADER_BYTES..];
    for &(at, width, _) in files::strings() {
        for claim in [(1u64 << 63) - 1, u64::MAX, 1 << 40] {
            let mut p = payload[..at].to_vec();
            p.extend_from_slice(&files::varint(claim));
            p.extend_from_slice(&payload[at + width..]);
            let (r, largest) = decode_recorded(&framed(&p));
            assert!(
                matches!(r, Err(CheckpointError::Corrupt { .. })),
                "string at {at} claiming {claim}: {r:?}"
            );
            assert!(largest <= allowed(&p), "{largest} bytes allocated");
        }
    }
}
