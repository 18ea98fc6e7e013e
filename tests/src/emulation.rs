//! The aarch64 build (`scripts/build-aarch64`, in `target-aarch64/`) run on this x86-64 machine
//! under qemu-user as a Cortex-A72, for the emulated end-to-end tests (`tests/emulated.rs`).
//!
//! The launcher `exec`s its children, so qemu must be reached through the kernel, not only by
//! the test: [`Aarch64::require`] registers a `binfmt_misc` entry of its own
//! (`astrea-aarch64-<pid>-<n>`, aarch64 ELF → `qemu-aarch64`) and removes it when dropped. The
//! CPU model and the library prefix reach every emulated process, the launcher's children
//! included, through qemu's environment variables `QEMU_CPU=cortex-a72` and `QEMU_LD_PREFIX`
//! (the prefix `scripts/bootstrap-aarch64` makes, whose `/proc/cpuinfo` libtorch's CPU detection
//! reads): the launcher passes its environment on to its children, and any binfmt entry for
//! aarch64 that runs `qemu-aarch64` honours them, so Debian's own `qemu-aarch64` entry
//! (`qemu-user-binfmt`), should it be registered too, runs the children the same way.
//!
//! Registering needs root: without it, [`Aarch64::require`] panics saying so (no silent skip).

use std::os::unix::fs::MetadataExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU32, Ordering};
use std::time::Duration;

use crate::launch::Binaries;
use crate::{pid_exists, repo_root};

/// Where the kernel's binfmt_misc file system is mounted.
const BINFMT: &str = "/proc/sys/fs/binfmt_misc";

/// The name of this crate's entries, before `<pid>-<n>`.
const ENTRY_PREFIX: &str = "astrea-aarch64-";

/// An aarch64 ELF executable's header (64-bit, little-endian, `e_machine` 183 = EM_AARCH64) and
/// the bits of it that must match: Debian's own `qemu-aarch64` entry, `/usr/lib/binfmt.d`.
const MAGIC: &str =
    r"\x7f\x45\x4c\x46\x02\x01\x01\x00\x00\x00\x00\x00\x00\x00\x00\x00\x02\x00\xb7\x00";
const MASK: &str =
    r"\xff\xff\xff\xff\xff\xff\xff\x00\xff\xff\xff\xff\xff\xff\xff\xff\xfe\xff\xff\xff";

/// The CPU qemu emulates: the flight board's. Any instruction an A72 lacks traps.
pub const CPU: &str = "cortex-a72";

/// The aarch64 build, its qemu prefix, and the binfmt entry that runs it while this lives.
pub struct Aarch64 {
    /// The aarch64 binaries (`target-aarch64/aarch64-unknown-linux-gnu/release`, or
    /// `$ASTREA_AARCH64_BIN_DIR`).
    pub bin_dir: PathBuf,
    /// The qemu prefix (`.deps/qemu-a72`).
    pub prefix: PathBuf,
    _binfmt: BinfmtEntry,
}

impl Aarch64 {
    /// Checks that the aarch64 binaries `names` are built and the rest of what the emulated
    /// tests need, and registers the binfmt entry; panics naming what is missing and how to get
    /// it.
    pub fn require(names: &[&str]) -> Self {
        let root = repo_root();
        let bin_dir = std::env::var_os("ASTREA_AARCH64_BIN_DIR").map_or_else(
            || root.join("target-aarch64/aarch64-unknown-linux-gnu/release"),
            PathBuf::from,
        );
        for name in names {
            assert!(
                bin_dir.join(name).is_file(),
                "{} is not built: run `make aarch64` (or scripts/bootstrap-aarch64, then \
                 ASTREA_AARCH64_PACKAGES=\"-p {name}\" scripts/build-aarch64; `make test` \
                 builds rl-controller only)",
                bin_dir.join(name).display()
            );
        }
        let prefix = root.join(".deps/qemu-a72");
        assert!(
            prefix.join("proc/cpuinfo").is_file(),
            "{} has no proc/cpuinfo: run scripts/bootstrap-aarch64",
            prefix.display()
        );
        let qemu = which("qemu-aarch64").unwrap_or_else(|| {
            panic!(
                "qemu-aarch64 is not on PATH: run scripts/bootstrap-aarch64 (Debian's qemu-user)"
            )
        });
        let binfmt = BinfmtEntry::register(&qemu);
        Self {
            bin_dir,
            prefix,
            _binfmt: binfmt,
        }
    }

    /// The path of the aarch64 binary `name`.
    pub fn bin(&self, name: &str) -> PathBuf {
        self.bin_dir.join(name)
    }

    /// The environment that makes qemu a Cortex-A72 with the prefix, for every emulated process.
    pub fn env(&self) -> [(&'static str, &str); 2] {
        [
            ("QEMU_CPU", CPU),
            ("QEMU_LD_PREFIX", self.prefix.to_str().unwrap()),
        ]
    }

    /// The launcher and its children, all from the aarch64 build, waiting up to `patience` for
    /// each event; the controller's heartbeat timeout is five minutes (an emulated process can
    /// stall for minutes on a loaded machine). The launcher is started through the same
    /// binfmt_misc entry as the children it `exec`s.
    pub fn binaries(&self, patience: Duration) -> Binaries {
        Binaries {
            launcher: self.bin("astrea"),
            dir: self.bin_dir.clone(),
            env: self
                .env()
                .iter()
                .map(|(k, v)| ((*k).to_owned(), (*v).to_owned()))
                .collect(),
            patience,
            heartbeat_timeout_s: 300.0,
        }
    }
}

/// The first `name` on `PATH`.
fn which(name: &str) -> Option<PathBuf> {
    std::env::split_paths(&std::env::var_os("PATH")?)
        .map(|d| d.join(name))
        .find(|p| p.is_file())
}

/// One registered binfmt_misc entry, removed on drop.
struct BinfmtEntry {
    path: PathBuf,
}

impl BinfmtEntry {
    /// Mounts binfmt_misc if it is not, removes this crate's entries left by dead test
    /// processes, and registers a new one for `qemu`.
    fn register(qemu: &Path) -> Self {
        // /proc/self belongs to the process's effective user.
        let root = std::fs::metadata("/proc/self").is_ok_and(|m| m.uid() == 0);
        assert!(
            root,
            "the emulated tests must run as root: the launcher execs aarch64 children, which \
             needs a binfmt_misc entry for qemu-aarch64, and registering one needs root \
             (run `make test` or `cargo test --release -p astrea-e2e --test emulated` as root)"
        );
        let dir = Path::new(BINFMT);
        if !dir.join("register").exists() {
            // Left mounted afterwards: unmounting would drop every entry, others' too.
            let status = std::process::Command::new("mount")
                .args(["-t", "binfmt_misc", "binfmt_misc", BINFMT])
                .status()
                .expect("run mount");
            assert!(
                status.success() && dir.join("register").exists(),
                "cannot mount binfmt_misc on {BINFMT} ({status}): the kernel needs \
                 CONFIG_BINFMT_MISC, and a container the right to mount it"
            );
        }
        remove_stale_entries(dir);
        static N: AtomicU32 = AtomicU32::new(0);
        let name = format!(
            "{ENTRY_PREFIX}{}-{}",
            std::process::id(),
            N.fetch_add(1, Ordering::Relaxed)
        );
        // No flags: the kernel runs `qemu BINARY ARGS…`, resolving qemu at each exec (no F),
        // argv[0] becomes the binary's path (no P), credentials are not taken from the binary
        // (no C).
        let line = format!(":{name}:M::{MAGIC}:{MASK}:{}:", qemu.display());
        std::fs::write(dir.join("register"), line).unwrap_or_else(|e| {
            panic!("cannot register the binfmt_misc entry {name} in {BINFMT}/register: {e}")
        });
        Self {
            path: dir.join(name),
        }
    }
}

impl Drop for BinfmtEntry {
    fn drop(&mut self) {
        // Writing -1 removes the entry.
        let _ = std::fs::write(&self.path, "-1");
    }
}

/// Removes the entries of this crate's name whose test process no longer exists (one killed
/// before its entry's drop ran); entries of other names, and of running tests, are left alone.
fn remove_stale_entries(dir: &Path) {
    let Ok(entries) = std::fs::read_dir(dir) else {
        return;
    };
    for entry in entries.filter_map(Result::ok) {
        let name = entry.file_name().to_string_lossy().into_owned();
        let Some(pid) = name
            .strip_prefix(ENTRY_PREFIX)
            .and_then(|rest| rest.split('-').next())
            .and_then(|p| p.parse::<u32>().ok())
        else {
            continue;
        };
        if !pid_exists(pid) {
            let _ = std::fs::write(entry.path(), "-1");
        }
    }
}
