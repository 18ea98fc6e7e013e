//! What `--check-config` accepts, the controller runs: for generated configs (every numeric
//! field of `[sac]`, `[reward]`, `[action]` and `[control]` drawn from its edges and from
//! values just outside them, see [`pick`]), a config that `rl-controller --check-config` accepts (exit 0) makes
//! the real binary run a simulated minute without a panic (exit 101) or any other failure; a
//! config it refuses is refused with exit 2 and a message naming the file. A second test checks
//! that the generator gives both kinds. Widths are drawn up
//! to 512 and buffers up to 10⁶ so that a case takes seconds; the memory check covers the
//! rest. 24 cases (each is two processes and libtorch loading); `PROPTEST_CASES` raises it.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::process::Command;

use proptest::prelude::*;
use proptest::strategy::ValueTree;

/// A value as TOML text: the first `valid` entries lie inside the field's range (its edges
/// among them) and are drawn 19 times in 20, the rest lie outside it, so that most cases
/// pass `--check-config` and the refusals still come up.
fn pick(values: &'static [&'static str], valid: usize) -> impl Strategy<Value = String> {
    prop_oneof![
        19 => prop::sample::select(&values[..valid]),
        1 => prop::sample::select(values),
    ]
    .prop_map(str::to_owned)
}

prop_compose! {
    fn config_text()(
        lr in pick(&["3e-4", "1e-12", "10.0", "0.0", "-1.0", "nan"], 3),
        buffer in pick(&["300", "1000000", "8", "1"], 3),
        starts in pick(&["0", "1", "30", "100"], 4),
        batch in pick(&["1", "8", "2000000"], 2),
        tau in pick(&["0.0", "0.005", "1.0", "1.5"], 3),
        gamma in pick(&["0.0", "0.99", "1.0", "-0.1"], 3),
        train_freq in pick(&["1", "7", "0"], 2),
        gradient_steps in pick(&["0", "1", "3", "1001"], 3),
        hidden in pick(&["[1]", "[256, 256]", "[512, 3, 512]", "[]", "[0]", "[100000000]"], 3),
        initial_alpha in pick(&["1.0", "1e-6", "1e6", "0.0", "inf"], 3),
        log_std in prop_oneof![
            19 => prop::sample::select(vec![(-20.0, 2.0), (-1.0, -0.5)]),
            1 => prop::sample::select(vec![(0.0, 0.0), (2.0, -20.0)]),
        ],
        survival in pick(&["0.1", "-5.0", "1e9", "nan"], 3),
        util in pick(&["1.0", "0.0", "-1e9", "inf"], 3),
        safety in pick(&["0.2", "0.0", "100.0", "-inf"], 3),
        band in pick(&["2.0", "0.0", "-1.0"], 2),
        penalty in pick(&["10.0", "0.0", "-10.0", "1e12", "nan"], 4),
        offline in pick(&["-0.8", "-1.0", "0.99", "1.0"], 3),
        checkpoint in pick(&["1", "3600", "0"], 2),
    ) -> String {
        format!(
            "[sac]\nlearning_rate = {lr}\nbuffer_size = {buffer}\nlearning_starts = {starts}\n\
             batch_size = {batch}\ntau = {tau}\ngamma = {gamma}\ntrain_freq = {train_freq}\n\
             gradient_steps = {gradient_steps}\nhidden = {hidden}\ninitial_alpha = {initial_alpha}\n\
             log_std_min = {:?}\nlog_std_max = {:?}\n\
             [reward]\nsurvival = {survival}\nutilisation_weight = {util}\nsafety_weight = {safety}\n\
             safety_band_c = {band}\nviolation_penalty = {penalty}\n\
             [action]\noffline_below = {offline}\n\
             [control]\ncheckpoint_every_steps = {checkpoint}\n",
            log_std.0, log_std.1
        )
    }
}

fn controller(config: &std::path::Path, extra: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_rl-controller"))
        .args(["--plant", "sim", "--scenario", "iss", "--mode", "auto"])
        .arg("--config")
        .arg(config)
        .args(extra)
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap()
}

proptest! {
    #![proptest_config({
        let mut c = prop_inputs::config(0xA57_0029);
        if std::env::var_os("PROPTEST_CASES").is_none() {
            c.cases = 24;
        }
        c
    })]

    #[test]
    fn a_config_check_config_accepts_runs_a_minute_without_failing(text in config_text()) {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("controller.toml");
        std::fs::write(&path, &text).unwrap();
        let check = controller(&path, &["--check-config"]);
        let stderr = String::from_utf8_lossy(&check.stderr);
        match check.status.code() {
            Some(0) => {
                static CASE: std::sync::atomic::AtomicU32 = std::sync::atomic::AtomicU32::new(0);
                let case = CASE.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                let prefix = format!("prop-{}-{case}", std::process::id());
                let run = controller(
                    &path,
                    &["--hours", "0.0167", "--speed", "max", "--seed", "1", "--prefix", &prefix],
                );
                prop_assert_eq!(
                    run.status.code(),
                    Some(0),
                    "accepted config failed to run:\n{}\n{}",
                    text,
                    String::from_utf8_lossy(&run.stderr)
                );
            }
            Some(2) => prop_assert!(stderr.contains("controller.toml"), "{stderr}"),
            other => prop_assert!(false, "--check-config exit {other:?}:\n{text}\n{stderr}"),
        }
    }
}

#[test]
fn both_outcomes_come_up() {
    // The property above means little if its generator never passes `--check-config`, or
    // never fails it.
    let mut runner = proptest::test_runner::TestRunner::deterministic();
    let (mut ok, mut refused) = (0, 0);
    for _ in 0..64 {
        let text = config_text().new_tree(&mut runner).unwrap().current();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("controller.toml");
        std::fs::write(&path, &text).unwrap();
        match controller(&path, &["--check-config"]).status.code() {
            Some(0) => ok += 1,
            _ => refused += 1,
        }
    }
    assert!(
        ok >= 8 && refused >= 8,
        "accepted {ok}, refused {refused} of 64"
    );
}
