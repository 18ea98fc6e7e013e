//! The prompt cache: the system prompt's computed KV state kept on disk, so that a supervisor
//! that starts again (after a crash, a reboot, or on a board where computing the prompt costs
//! a minute) loads it instead of decoding the prefix again.
//!
//! One entry per model, prompt version and thermal limit, in a directory given with
//! `--prompt-cache`: `<key>.kv` is llama.cpp's own sequence-state file (the prefix's tokens and
//! its K and V rows), `<key>.json` says what it was computed for ([`Identity`]), the digest and
//! length of the `.kv` file, and who wrote it. The key is a digest of the identity, so a new
//! model, prompt or limit gets a new entry; nothing is ever used that was computed for
//! something else. An entry is used only when its identity equals this run's, its `.kv` file
//! has the recorded digest, llama.cpp accepts it (it checks the layer count, the K/V types and
//! row sizes itself), and the tokens in it are the prefix's tokens. Anything else (missing,
//! corrupt, stale, unreadable) is a warning: the prefix is decoded as without a cache and the
//! entry written again. A cache that cannot be written is a warning too; the run goes on.
//!
//! The state holds floats in llama.cpp's K/V type (f16 by default), the same bits on every
//! little-endian machine, so an entry computed on x86-64 loads on aarch64 (the emulated tests
//! do this: the ground prepares it with `llm-supervisor prompt-cache`, the board loads it).
//! It is not bit-identical to the one the other machine would compute: their kernels round
//! differently, as their decisions do anyway.

use std::io::Read;
use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

/// What a cache entry was computed for; an entry is used only when all of it matches.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    /// Format of these files (1).
    pub format: u32,
    /// The model's tensors, bytes (llama.cpp's reading; the file's length is in the fingerprint).
    pub model_bytes: u64,
    /// [`model_fingerprint`] of the model file: two models of one shape and size (a base and an
    /// instruct model, two fine-tunes) differ here.
    pub model_fingerprint: String,
    /// The model's parameter count, layers, embedding width and vocabulary (llama.cpp's
    /// reading of the GGUF file).
    pub model_params: u64,
    /// Transformer layers.
    pub model_layers: u32,
    /// Embedding width.
    pub model_embd: i32,
    /// Vocabulary size.
    pub model_vocab: i32,
    /// Prompt version (`v1`, `v2`).
    pub prompt_version: String,
    /// Thermal limit the system prompt was written for, °C.
    pub limit_c: f64,
    /// SHA-256 of the prefix's text (the chat template's rendering up to the window's content).
    pub prefix_sha256: String,
    /// Tokens in the prefix.
    pub prefix_tokens: usize,
}

/// The `<key>.json` beside a `.kv` file.
#[derive(Debug, Clone, Serialize, Deserialize)]
struct Sidecar {
    identity: Identity,
    /// SHA-256 of the `.kv` file.
    kv_sha256: String,
    /// Its length, bytes.
    kv_bytes: u64,
    /// `llm-supervisor <version> <arch>` that computed it.
    written_by: String,
}

/// Format of the cache files.
pub const FORMAT: u32 = 1;

/// SHA-256 of `bytes`, hex.
pub fn sha256_hex(bytes: &[u8]) -> String {
    hex(&Sha256::digest(bytes))
}

fn hex(d: &[u8]) -> String {
    d.iter().map(|b| format!("{b:02x}")).collect()
}

/// SHA-256 of a file's contents, hex, and its length.
fn file_digest(path: &Path) -> std::io::Result<(String, u64)> {
    let mut f = std::fs::File::open(path)?;
    let mut h = Sha256::new();
    let mut buf = vec![0u8; 1 << 20];
    let mut n = 0u64;
    loop {
        let k = f.read(&mut buf)?;
        if k == 0 {
            break;
        }
        h.update(&buf[..k]);
        n += k as u64;
    }
    Ok((hex(&h.finalize()), n))
}

/// Pieces of the model file a fingerprint reads, and their size: 16 × 64 KiB, spread evenly.
const FINGERPRINT_PIECES: u64 = 16;
const FINGERPRINT_PIECE: usize = 64 << 10;

/// A fingerprint of a model file: SHA-256 of its length and 16 pieces of 64 KiB spread evenly
/// over it (the first at the start, the last at the end), so 1 MiB is read whatever the model's
/// size. Weights differ all through two different models, so their fingerprints differ; a full
/// digest of a gigabyte on the board would cost seconds at every start.
pub fn model_fingerprint(path: &Path) -> std::io::Result<String> {
    use std::io::{Seek, SeekFrom};
    let mut f = std::fs::File::open(path)?;
    let len = f.metadata()?.len();
    let mut h = Sha256::new();
    h.update(len.to_le_bytes());
    let mut buf = vec![0u8; FINGERPRINT_PIECE];
    let span = len.saturating_sub(FINGERPRINT_PIECE as u64);
    for i in 0..FINGERPRINT_PIECES {
        f.seek(SeekFrom::Start(span * i / (FINGERPRINT_PIECES - 1)))?;
        let mut got = 0;
        while got < buf.len() {
            let k = f.read(&mut buf[got..])?;
            if k == 0 {
                break;
            }
            got += k;
        }
        h.update(&buf[..got]);
    }
    Ok(hex(&h.finalize()))
}

/// One entry's two paths.
#[derive(Debug, Clone)]
pub struct Entry {
    /// llama.cpp's sequence-state file.
    pub kv: PathBuf,
    /// The sidecar.
    pub json: PathBuf,
    identity: Identity,
}

/// Why an entry was not used.
#[derive(Debug, thiserror::Error)]
pub enum Miss {
    /// No entry for this identity yet.
    #[error("no entry yet")]
    Absent,
    /// The sidecar cannot be read or parsed.
    #[error("its description {path} is unreadable: {why}")]
    BadSidecar {
        /// The sidecar.
        path: PathBuf,
        /// What went wrong.
        why: String,
    },
    /// The sidecar describes something else (a key collision or a hand-edited file).
    #[error("it was computed for something else ({0})")]
    Stale(String),
    /// The `.kv` file's digest or length is not the recorded one.
    #[error("{path} is not the file that was written (digest or length differs)")]
    Corrupt {
        /// The `.kv` file.
        path: PathBuf,
    },
    /// An I/O error reading the `.kv` file.
    #[error("{path}: {why}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        why: String,
    },
}

impl Entry {
    /// The entry of `identity` in `dir`.
    pub fn new(dir: &Path, identity: Identity) -> Self {
        // Plain numbers and strings serialise; the key only names the file, the identity check
        // decides.
        let key = sha256_hex(&serde_json::to_vec(&identity).unwrap_or_default());
        let stem = format!("prefix-{}", &key[..16]);
        Self {
            kv: dir.join(format!("{stem}.kv")),
            json: dir.join(format!("{stem}.json")),
            identity,
        }
    }

    /// Checks the entry before llama.cpp reads it: the sidecar is there, describes this
    /// identity, and the `.kv` file has its digest and length.
    pub fn check(&self) -> Result<(), Miss> {
        let text = match std::fs::read_to_string(&self.json) {
            Ok(t) => t,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Err(Miss::Absent),
            Err(e) => {
                return Err(Miss::BadSidecar {
                    path: self.json.clone(),
                    why: e.to_string(),
                });
            }
        };
        let side: Sidecar = serde_json::from_str(&text).map_err(|e| Miss::BadSidecar {
            path: self.json.clone(),
            why: e.to_string(),
        })?;
        if side.identity != self.identity {
            return Err(Miss::Stale(format!(
                "{:?} against this run's {:?}",
                side.identity, self.identity
            )));
        }
        let (digest, bytes) = file_digest(&self.kv).map_err(|e| Miss::Io {
            path: self.kv.clone(),
            why: e.to_string(),
        })?;
        if digest != side.kv_sha256 || bytes != side.kv_bytes {
            return Err(Miss::Corrupt {
                path: self.kv.clone(),
            });
        }
        Ok(())
    }

    /// A temporary path beside the `.kv` file, for llama.cpp to write into before the rename.
    pub fn kv_tmp(&self) -> PathBuf {
        self.kv
            .with_extension(format!("kv.tmp{}", std::process::id()))
    }

    /// Publishes a `.kv` file llama.cpp has written at [`Entry::kv_tmp`]: its sidecar is
    /// written, then both are renamed into place (the sidecar last, so a reader never sees a
    /// sidecar whose file is not yet there; a torn pair fails the digest check).
    pub fn publish(&self) -> std::io::Result<()> {
        let tmp = self.kv_tmp();
        let (kv_sha256, kv_bytes) = file_digest(&tmp)?;
        let side = Sidecar {
            identity: self.identity.clone(),
            kv_sha256,
            kv_bytes,
            written_by: format!(
                "llm-supervisor {} {}",
                env!("CARGO_PKG_VERSION"),
                std::env::consts::ARCH
            ),
        };
        let json_tmp = self
            .json
            .with_extension(format!("json.tmp{}", std::process::id()));
        let text = serde_json::to_string_pretty(&side).map_err(std::io::Error::other)?;
        std::fs::write(&json_tmp, text + "\n")?;
        std::fs::rename(&tmp, &self.kv)?;
        std::fs::rename(&json_tmp, &self.json)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn identity() -> Identity {
        Identity {
            format: FORMAT,
            model_bytes: 100,
            model_fingerprint: "f".into(),
            model_params: 135,
            model_layers: 30,
            model_embd: 576,
            model_vocab: 49152,
            prompt_version: "v2".into(),
            limit_c: 60.0,
            prefix_sha256: sha256_hex(b"prefix"),
            prefix_tokens: 400,
        }
    }

    #[test]
    fn a_published_entry_passes_its_check_and_a_changed_byte_does_not() {
        let dir = tempfile::tempdir().unwrap();
        let e = Entry::new(dir.path(), identity());
        assert!(matches!(e.check(), Err(Miss::Absent)));
        std::fs::write(e.kv_tmp(), b"state bytes").unwrap();
        e.publish().unwrap();
        assert!(!e.kv_tmp().exists());
        e.check().unwrap();
        std::fs::write(&e.kv, b"state bytez").unwrap();
        assert!(matches!(e.check(), Err(Miss::Corrupt { .. })));
        std::fs::write(&e.json, b"{ not json").unwrap();
        assert!(matches!(e.check(), Err(Miss::BadSidecar { .. })));
    }

    /// Two files of one length that differ near the end (as two fine-tunes' weights do) have
    /// other fingerprints; the same bytes the same one; a file shorter than a piece works.
    #[test]
    fn the_fingerprint_tells_files_of_one_size_apart() {
        let dir = tempfile::tempdir().unwrap();
        let (a, b, c) = (
            dir.path().join("a"),
            dir.path().join("b"),
            dir.path().join("c"),
        );
        let mut bytes = vec![7u8; 3 << 20];
        std::fs::write(&a, &bytes).unwrap();
        std::fs::write(&c, &bytes).unwrap();
        let n = bytes.len();
        bytes[n - 10] = 8;
        std::fs::write(&b, &bytes).unwrap();
        let fa = model_fingerprint(&a).unwrap();
        assert_eq!(fa, model_fingerprint(&c).unwrap());
        assert_ne!(fa, model_fingerprint(&b).unwrap());
        std::fs::write(&a, b"tiny").unwrap();
        assert_ne!(model_fingerprint(&a).unwrap(), fa);
        assert!(model_fingerprint(&dir.path().join("missing")).is_err());
    }

    #[test]
    fn another_identity_has_another_key_and_a_foreign_sidecar_is_stale() {
        let dir = tempfile::tempdir().unwrap();
        let a = Entry::new(dir.path(), identity());
        let mut other = identity();
        other.limit_c = 57.0;
        let b = Entry::new(dir.path(), other.clone());
        assert_ne!(a.kv, b.kv);
        std::fs::write(a.kv_tmp(), b"state").unwrap();
        a.publish().unwrap();
        // B's sidecar replaced by A's: B refuses it.
        std::fs::copy(&a.json, &b.json).unwrap();
        std::fs::copy(&a.kv, &b.kv).unwrap();
        assert!(matches!(b.check(), Err(Miss::Stale(_))));
    }
}
