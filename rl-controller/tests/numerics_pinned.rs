//! The numbers of a short run, pinned: the sha256 of the CSVs that `rl-controller --plant sim
//! --scenario iss --mode auto --speed max --hours 0.25 --seed 0 --record DIR` writes under the
//! default `--kernels portable` (a quarter hour: 900 control steps, some 800 learner updates).
//! These are the same on every x86-64 CPU with AVX2 and FMA, and change only when the
//! numerics change (kernels, learner, plant, reward, recording): a change of digest is a
//! decision, to be made with a version bump so that the lab re-runs (`docs/learner.md`).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::Command;

use sha2::{Digest, Sha256};

/// The recording's digests: (file, sha256).
const PINNED: [(&str, &str); 3] = [
    (
        "episodes.csv",
        "514c7dfc2bdb9052eb7c7b8e10ab12ca0772fc8ac853a28988193346a00b849e",
    ),
    (
        "telemetry.csv",
        "00745598211bec367fd603ad2654e36bfa89c0459d4b9e4ccf887c15c7842add",
    ),
    (
        "alpha.csv",
        "e3b0c44298fc1c149afbf4c8996fb92427ae41e4649b934ca495991b7852b855",
    ),
];

fn sha256(path: &Path) -> String {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    Sha256::digest(bytes)
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect()
}

fn portable_runs_here() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma")
    }
    #[cfg(not(target_arch = "x86_64"))]
    false
}

#[test]
#[cfg_attr(
    debug_assertions,
    ignore = "a quarter hour of learning: run with --release"
)]
fn a_quarter_hour_of_the_iss_baseline_gives_its_pinned_digests() {
    if !portable_runs_here() {
        eprintln!("skipped: --kernels portable needs an x86-64 CPU with AVX2 and FMA");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let prefix = format!("pinned-{}", std::process::id());
    let out = Command::new(env!("CARGO_BIN_EXE_rl-controller"))
        .args(["--plant", "sim", "--scenario", "iss", "--mode", "auto"])
        .args([
            "--speed", "max", "--hours", "0.25", "--seed", "0", "--prefix", &prefix,
        ])
        .arg("--record")
        .arg(dir.path())
        .env_remove("ATEN_CPU_CAPABILITY")
        .env_remove("MKL_CBWR")
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let machine = run_record::read_machine(dir.path()).unwrap().unwrap();
    assert_eq!(
        (machine.kernels.as_str(), machine.products.as_str()),
        ("portable", "gemm")
    );
    let all: Vec<(&str, String)> = PINNED
        .iter()
        .map(|&(name, _)| (name, sha256(&dir.path().join(name))))
        .collect();
    for (&(name, want), (_, got)) in PINNED.iter().zip(&all) {
        assert_eq!(
            got, want,
            "{name} of the pinned quarter-hour run changed (all now: {all:?}). A new digest \
             is a change of the numerics (kernels, learner, plant, reward or recording): if it \
             is meant, bump the version (ASTREA's, so that the lab's run keys change and it \
             re-runs) and pin the new digests here; if not, find what changed the numbers."
        );
    }
}
