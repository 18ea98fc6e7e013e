//! `astrea experiment` end to end: the real launcher running the real controller and the mock
//! supervisor over iceoryx2, a short ISS short-cycle experiment (0.4 simulated hours, so one
//! 15-minute window is decided per repetition). Checks the files and `results.json`'s schema,
//! that a fixed seed with a modelled latency gives the same results twice, resume, Ctrl-C, and
//! `astrea report`. `astrea` hands these commands over to `astrea-lab`, which must sit next to
//! it (`cargo build --release --workspace --bins` builds both).
//!
//! The tests run one at a time (a lock): each runs learning controllers, and CI has 2 cores.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::Path;
use std::process::{Command, Output, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use astrea_e2e::{bin, wait_until};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;
use serde_json::Value;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
const PATIENCE: Duration = Duration::from_secs(600);

fn experiment_args(out: &Path, extra: &[&str]) -> Vec<String> {
    let mut v: Vec<String> = [
        "experiment",
        "--scenario",
        "iss-short",
        "--hours",
        "0.4",
        "--supervisor",
        "mock",
        "--latency",
        "paper",
        "--speed",
        "max",
        "--seed",
        "7",
        "--log-format",
        "json",
        "--out",
    ]
    .iter()
    .map(|s| (*s).to_owned())
    .collect();
    v.push(out.to_string_lossy().into_owned());
    v.extend(extra.iter().map(|s| (*s).to_owned()));
    v
}

fn experiment(out: &Path, extra: &[&str]) -> Output {
    run_experiment(&experiment_args(out, extra))
}

/// `astrea <args>`, which must succeed.
fn run_experiment(args: &[String]) -> Output {
    let out = Command::new(bin("astrea"))
        .args(args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "astrea experiment failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

fn results(dir: &Path) -> Value {
    serde_json::from_str(&std::fs::read_to_string(dir.join("results.json")).unwrap()).unwrap()
}

fn keys(v: &Value) -> Vec<String> {
    let mut k: Vec<String> = v.as_object().unwrap().keys().cloned().collect();
    k.sort();
    k
}

fn csv_rows(path: &Path) -> Vec<csv::StringRecord> {
    csv::Reader::from_path(path)
        .unwrap()
        .records()
        .map(Result::unwrap)
        .collect()
}

fn check_schema(r: &Value, repetitions: u64) {
    for key in [
        "scenario",
        "hours",
        "repetitions",
        "window_min",
        "limit_c",
        "supervisor",
        "latency_model",
        "baseline",
        "agentic",
        "llm",
        "wall_s",
    ] {
        assert!(r.get(key).is_some(), "results.json lacks {key}: {r}");
    }
    assert_eq!(r["scenario"], "iss-short");
    assert_eq!(r["hours"], 0.4);
    assert_eq!(r["repetitions"], repetitions);
    assert_eq!(r["window_min"], 15.0);
    assert_eq!(r["limit_c"], 57.0);
    assert_eq!(r["supervisor"], "mock");
    assert_eq!(r["latency_model"], "paper");
    for arm in ["baseline", "agentic"] {
        assert_eq!(
            keys(&r[arm]),
            [
                "cpu_util_pct",
                "cpu_util_range_pct",
                "episode_steps",
                "violations"
            ],
            "{arm}"
        );
        for metric in [
            "violations",
            "episode_steps",
            "cpu_util_pct",
            "cpu_util_range_pct",
        ] {
            assert_eq!(keys(&r[arm][metric]), ["mean", "std"], "{arm}.{metric}");
            assert!(r[arm][metric]["mean"].as_f64().unwrap() >= 0.0);
        }
        // 0.4 h of ISS at full load: the plant violates within minutes (docs/plant.md).
        assert!(
            r[arm]["violations"]["mean"].as_f64().unwrap() > 0.0,
            "{arm}"
        );
    }
    assert_eq!(keys(&r["llm"]), ["decisions", "latency_s", "valid"]);
    assert_eq!(keys(&r["llm"]["latency_s"]), ["max", "p50", "p90"]);
    // One decided window (0–15 min) per repetition; the mock's decisions are valid.
    assert_eq!(r["llm"]["decisions"], repetitions);
    assert_eq!(r["llm"]["valid"], repetitions);
    // The paper's first latency, 142.2 s, applied at the next control step.
    assert_eq!(r["llm"]["latency_s"]["p50"], 143.0);
    assert!(r["wall_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn astrea_hands_its_subcommands_over_with_their_own_help() {
    assert!(bin("astrea-lab").is_file());
    for (sub, option) in [
        ("experiment", "--scenario"),
        ("report", "<DIR>"),
        ("demo", "--model"),
        ("plant", "--policy"),
        ("calibrate", "--seeds"),
        ("dose-response", "--alphas"),
        ("headroom", "--report-only"),
        ("learners", "--oracle-margins-sd"),
        ("sweep", "run-one"),
        ("compare", "<A>"),
        ("family", "<DIRS>"),
        ("bench", "pendulum"),
        ("top", "--once"),
    ] {
        let out = Command::new(bin("astrea"))
            .args([sub, "--help"])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&out.stdout);
        assert!(out.status.success(), "astrea {sub} --help: {}", out.status);
        assert!(
            text.contains(&format!("Usage: astrea {sub} ")),
            "astrea {sub} --help:\n{text}"
        );
        assert!(text.contains(option), "astrea {sub} --help:\n{text}");
    }
    // A bad command line is the lab's exit code 2, with the usage under `astrea`'s name.
    let out = Command::new(bin("astrea"))
        .args(["experiment", "--scenario", "mars"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let text = String::from_utf8_lossy(&out.stderr);
    assert!(text.contains("invalid value 'mars'"), "{text}");
}

#[test]
fn astrea_plant_runs_a_baseline_in_the_lab_without_the_learner() {
    let out = Command::new(bin("astrea"))
        .args([
            "plant",
            "--scenario",
            "iss",
            "--policy",
            "all-min",
            "--hours",
            "1",
            "--json",
        ])
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let r: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    // All cores at the lowest point never reach the limit: one truncated hour-long episode.
    assert_eq!(
        (r["policy"].as_str(), r["violations"].as_u64()),
        (Some("all-min"), Some(0))
    );
    assert_eq!(r["episode_steps_mean"], 3600.0);
    // The controller no longer has a plant command: the plant is not the learner's business.
    let out = Command::new(bin("rl-controller"))
        .args(["plant", "--help"])
        .output()
        .unwrap();
    assert!(!out.status.success());
}

#[test]
#[expect(
    clippy::too_many_lines,
    reason = "one end-to-end scenario, read top to bottom as the steps it checks"
)]
fn an_experiment_writes_its_files_reproducibly_resumes_and_re_renders() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let root = tempfile::tempdir().unwrap();
    let a = root.path().join("a/out");
    let b = root.path().join("b/out");
    let first = experiment(&a, &["--repetitions", "2", "--jobs", "2"]);
    let stdout = String::from_utf8_lossy(&first.stdout);
    assert!(
        stdout.contains("| violations |"),
        "no table printed:\n{stdout}"
    );
    assert!(stdout.contains("4 of 4 runs finished (4 now)"), "{stdout}");

    // Files.
    for f in [
        "results.json",
        "runs.csv",
        "episodes.csv",
        "alpha.csv",
        "telemetry.csv",
        "report.md",
    ] {
        assert!(a.join(f).is_file(), "{f} missing");
    }
    for fig in ["episode_length", "temperature", "alpha", "latency"] {
        let png = std::fs::read(a.join(format!("{fig}.png"))).unwrap();
        assert_eq!(&png[..8], b"\x89PNG\r\n\x1a\n", "{fig}.png is not a PNG");
        let svg = std::fs::read_to_string(a.join(format!("{fig}.svg"))).unwrap();
        assert!(svg.contains("<svg"), "{fig}.svg is not an SVG");
    }
    let r = results(&a);
    check_schema(&r, 2);
    let runs = csv_rows(&a.join("runs.csv"));
    assert_eq!(runs.len(), 4);
    let alpha = csv_rows(&a.join("alpha.csv"));
    assert_eq!(alpha.len(), 2);
    // The run store sits next to --out, one directory per run, baseline shared by key.
    let store: Vec<String> = std::fs::read_dir(root.path().join("a/runs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert_eq!(store.len(), 4, "{store:?}");
    assert_eq!(store.iter().filter(|n| n.contains("baseline")).count(), 2);
    let report = std::fs::read_to_string(a.join("report.md")).unwrap();
    assert!(report.contains("The paper's figures"), "{report}");

    // Same command, another store: identical results apart from wall time and how they were
    // made (the date, the --out on the command line).
    experiment(&b, &["--repetitions", "2", "--jobs", "2"]);
    let (mut ra, mut rb) = (r.clone(), results(&b));
    for r in [&mut ra, &mut rb] {
        let o = r.as_object_mut().unwrap();
        o.remove("wall_s");
        assert!(
            o.remove("provenance").is_some(),
            "results.json has no provenance"
        );
    }
    assert_eq!(
        ra, rb,
        "a fixed seed with a modelled latency must reproduce results.json"
    );
    assert_eq!(
        std::fs::read(a.join("episodes.csv")).unwrap(),
        std::fs::read(b.join("episodes.csv")).unwrap()
    );

    // Again with the same --out: everything is found, nothing runs.
    let again = experiment(&a, &["--repetitions", "2"]);
    let stdout = String::from_utf8_lossy(&again.stdout);
    assert!(stdout.contains("4 of 4 runs finished (0 now)"), "{stdout}");

    // More repetitions: only the new ones run.
    let more = experiment(&b, &["--repetitions", "3", "--jobs", "2"]);
    let stdout = String::from_utf8_lossy(&more.stdout);
    assert!(stdout.contains("6 of 6 runs finished (2 now)"), "{stdout}");
    assert_eq!(results(&b)["finished"]["agentic"], 3);

    // `astrea report` rebuilds report, figures and results.json from the CSVs.
    for f in [
        "report.md",
        "temperature.png",
        "latency.svg",
        "results.json",
    ] {
        std::fs::remove_file(a.join(f)).ok();
    }
    std::fs::write(a.join("results.json"), serde_json::to_string(&r).unwrap()).unwrap();
    let rep = Command::new(bin("astrea"))
        .arg("report")
        .arg(&a)
        .output()
        .unwrap();
    assert!(
        rep.status.success(),
        "{}",
        String::from_utf8_lossy(&rep.stderr)
    );
    assert!(a.join("report.md").is_file() && a.join("temperature.png").is_file());
    assert!(a.join("latency.svg").is_file());
    assert_eq!(results(&a), r);
}

/// The content-free control supervisor is a real process like the others, and its decisions
/// are a function of the seed: two experiments with the same seed decide the same windows with
/// the same tools and α, and every decision is valid and applied.
#[test]
fn the_random_control_supervisor_is_reproducible_for_a_seed() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let root = tempfile::tempdir().unwrap();
    let decisions = |dir: &str| {
        let out = root.path().join(dir).join("out");
        let mut args = experiment_args(&out, &["--repetitions", "1"]);
        for (flag, value) in [("--supervisor", "random"), ("--hours", "1")] {
            let at = args.iter().position(|a| a == flag).unwrap();
            args[at + 1] = value.to_owned();
        }
        run_experiment(&args);
        assert_eq!(results(&out)["supervisor"], "random");
        csv_rows(&out.join("alpha.csv"))
            .iter()
            .map(|r| {
                // arm, rep, seed, then the controller's row: window, asked_at_s, applied_at_s,
                // tool, alpha, latency_s, inference_s, status, lever, value.
                assert_eq!((&r[10], &r[11]), ("applied", "alpha"), "{r:?}");
                // seed, window, asked_at_s, tool, alpha (the wall-clock columns left out).
                [2usize, 3, 4, 6, 7].map(|i| r[i].to_owned()).to_vec()
            })
            .collect::<Vec<_>>()
    };
    let (a, b) = (decisions("a"), decisions("b"));
    // Windows 0–2 (the 4th closes as the hour ends).
    assert_eq!(a.len(), 3, "one decision per 15-minute window: {a:?}");
    assert_eq!(a, b);
}

/// `--lever`: the supervisor moves another lever (here the reward's safety weight, by the
/// random control supervisor), the controller applies its decisions within that lever's
/// bounds, the agentic runs are other runs than α's on the same baselines, and the results,
/// the report and a figure of its own say which lever it was.
#[test]
fn an_experiment_on_another_lever_moves_that_lever_in_the_agentic_arm() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let mut args = experiment_args(&out, &["--repetitions", "1", "--lever", "safety-weight"]);
    for (flag, value) in [("--supervisor", "random"), ("--hours", "1")] {
        let at = args.iter().position(|a| a == flag).unwrap();
        args[at + 1] = value.to_owned();
    }
    run_experiment(&args);
    let r = results(&out);
    assert_eq!(r["lever"], "safety-weight");
    assert!(r.get("learner").is_none(), "plain SAC is not named: {r}");
    let rows = csv_rows(&out.join("alpha.csv"));
    assert_eq!(rows.len(), 3, "one decision per 15-minute window: {rows:?}");
    let mut moved = false;
    for row in &rows {
        // arm, rep, seed, window, asked_at_s, applied_at_s, tool, alpha, latency_s,
        // inference_s, status, lever, value.
        assert_eq!(
            (&row[10], &row[11]),
            ("applied", "safety-weight"),
            "{row:?}"
        );
        let value: f64 = row[12].parse().unwrap();
        assert!((0.0..=1.0).contains(&value), "{row:?}");
        moved |= value != 0.2;
    }
    assert!(moved, "the random supervisor moved the weight: {rows:?}");
    let runs: Vec<String> = std::fs::read_dir(root.path().join("runs"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(
        runs.iter()
            .any(|n| n.contains("-random-safety-weight-w15-")),
        "{runs:?}"
    );
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("the supervisor moves `safety-weight`")
            && report.contains("No pair is identical step for step.")
            && report.contains("![lever](lever.png)")
            // The paper moved α only: its figures are not this experiment's.
            && !report.contains("The paper's figures"),
        "{report}"
    );
    assert!(out.join("lever.svg").metadata().unwrap().len() > 0);

    // A lever the learner does not have is refused before anything runs.
    let mut args = experiment_args(&root.path().join("cost"), &["--lever", "cost-target"]);
    let at = args.iter().position(|a| a == "--supervisor").unwrap();
    args[at + 1] = "random".to_owned();
    let refused = Command::new(bin("astrea"))
        .args(&args)
        .stdin(Stdio::null())
        .output()
        .unwrap();
    assert_eq!(refused.status.code(), Some(2));
    let stderr = String::from_utf8_lossy(&refused.stderr);
    assert!(stderr.contains("--learner sac-lagrangian"), "{stderr}");
    assert!(!root.path().join("cost").exists(), "nothing was written");
}

/// The plant's procedure options reach both arms' controllers (through a `[procedure]` config
/// each run directory keeps) and the results say which were used.
#[test]
fn plant_procedure_options_reach_both_arms_and_the_results() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let mut args = experiment_args(
        &out,
        &[
            "--repetitions",
            "1",
            "--sensors",
            "board",
            "--violation",
            ">",
        ],
    );
    let at = args.iter().position(|a| a == "--hours").unwrap();
    args[at + 1] = "0.1".to_owned();
    run_experiment(&args);
    assert_eq!(results(&out)["procedure"], "sensors board, violation >");
    let configs: Vec<String> = std::fs::read_dir(root.path().join("runs"))
        .unwrap()
        .map(|e| std::fs::read_to_string(e.unwrap().path().join("procedure.toml")).unwrap())
        .collect();
    assert_eq!(configs.len(), 2, "one per arm");
    for c in configs {
        assert_eq!(c, "[procedure]\nsensors = \"board\"\nviolation = \">\"\n");
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("plant procedure sensors board, violation >"),
        "{report}"
    );
}

#[test]
fn ctrl_c_keeps_the_finished_runs_and_the_next_invocation_does_the_rest() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let root = tempfile::tempdir().unwrap();
    let out = root.path().join("out");
    let store = root.path().join("runs");
    let mut child = Command::new(bin("astrea"))
        .args(experiment_args(
            &out,
            &["--repetitions", "1", "--jobs", "1"],
        ))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    // With one job the baseline runs first; interrupt once it has finished.
    let done_baseline = || {
        std::fs::read_dir(&store).ok()?.find_map(|e| {
            let p = e.ok()?.path();
            let run: Value =
                serde_json::from_str(&std::fs::read_to_string(p.join("run.json")).ok()?).ok()?;
            (p.to_string_lossy().contains("baseline") && run["completed"] == true).then_some(p)
        })
    };
    let baseline = wait_until(PATIENCE, "the baseline run to finish", || {
        assert!(child.try_wait().unwrap().is_none(), "astrea exited early");
        done_baseline()
    });
    // The agentic run is under way once its directory exists.
    wait_until(PATIENCE, "the agentic run to start", || {
        std::fs::read_dir(&store)
            .ok()?
            .filter_map(Result::ok)
            .any(|e| e.file_name().to_string_lossy().contains("mock"))
            .then_some(())
    });
    kill(Pid::from_raw(child.id() as i32), Signal::SIGINT).unwrap();
    let status = wait_until(PATIENCE, "astrea to stop", || child.try_wait().unwrap());
    assert_eq!(status.code(), Some(130), "interrupted runs exit with 130");
    assert!(
        baseline.join("run.json").is_file(),
        "the finished run was kept"
    );
    // A stopped controller records its run as not completed (or never got to write it).
    let agentic_done = std::fs::read_dir(&store)
        .unwrap()
        .filter_map(Result::ok)
        .filter(|e| e.file_name().to_string_lossy().contains("mock"))
        .any(|e| {
            std::fs::read_to_string(e.path().join("run.json"))
                .ok()
                .and_then(|t| serde_json::from_str::<Value>(&t).ok())
                .is_some_and(|v| v["completed"] == true)
        });
    assert!(!agentic_done, "the interrupted run must not look finished");

    let rest = experiment(&out, &["--repetitions", "1", "--jobs", "1"]);
    let stdout = String::from_utf8_lossy(&rest.stdout);
    assert!(stdout.contains("2 of 2 runs finished (1 now)"), "{stdout}");
    assert_eq!(results(&out)["finished"]["agentic"], 1);
}

/// `astrea headroom` on a tiny spec: every setting and the default run once per seed as real
/// controllers, the setting's schedule reaches its controller, and the report pairs them.
#[test]
fn a_headroom_map_runs_each_setting_against_the_default_and_reports_the_pairs() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let dir = tempfile::tempdir().unwrap();
    let spec = dir.path().join("map.toml");
    std::fs::write(
        &spec,
        r#"
name = "tiny"
runs_dir = "runs"
out = "out"
plants = ["iss"]
learners = ["sac"]
seeds = [0, 1]
hours = 0.1
[[setting]]
name = "safety 0.6"
schedule = [{ lever = "safety-weight", piecewise = { at_h = [0], values = [0.6] } }]
"#,
    )
    .unwrap();
    let args = |extra: &[&str]| -> Vec<String> {
        ["headroom", spec.to_str().unwrap(), "--log-format", "json"]
            .iter()
            .chain(extra)
            .map(|s| (*s).to_owned())
            .collect()
    };
    let before = run_experiment(&args(&["--plan"]));
    let before = String::from_utf8_lossy(&before.stdout);
    assert!(before.contains("iss sac: 0 of 4 runs done"), "{before}");
    run_experiment(&args(&["--jobs", "2"]));
    let after = run_experiment(&args(&["--plan"]));
    let after = String::from_utf8_lossy(&after.stdout);
    assert!(after.contains("iss sac: 4 of 4 runs done"), "{after}");
    let rows = csv_rows(&dir.path().join("out/headroom.csv"));
    assert_eq!(rows.len(), 4, "2 seeds × (default + 1 setting)");
    let settings: Vec<&str> = rows.iter().map(|r| &r[2]).collect();
    assert_eq!(settings, ["default", "safety 0.6", "default", "safety 0.6"]);
    let md = std::fs::read_to_string(dir.path().join("out/headroom.md")).unwrap();
    assert!(
        md.contains("## iss, sac") && md.contains("| safety 0.6 | safety-weight |"),
        "{md}"
    );
    // Two pairs give an interval: the figure is drawn and the report shows it.
    let svg = std::fs::read_to_string(dir.path().join("out/headroom.svg")).unwrap();
    assert!(svg.contains("safety 0.6"), "{svg}");
    assert!(md.contains("](headroom.png)"), "{md}");
    // Every run in: the lever gets its verdict (whichever it is), not `incomplete`.
    let levers = csv_rows(&dir.path().join("out/levers.csv"));
    assert_eq!(levers.len(), 1, "{levers:?}");
    assert_eq!((&levers[0][0], &levers[0][2]), ("iss", "safety-weight"));
    assert!(
        ["headroom", "no headroom detected"].contains(&&levers[0][3]),
        "{levers:?}"
    );
    assert!(md.contains("| iss | sac | safety-weight |"), "{md}");
    // The setting's runs got their schedule; the default's did not.
    let runs: Vec<_> = std::fs::read_dir(dir.path().join("runs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    let scheduled: Vec<_> = runs
        .iter()
        .filter(|r| {
            std::fs::read_to_string(r.join("procedure.toml"))
                .is_ok_and(|t| t.contains("safety-weight"))
        })
        .collect();
    assert_eq!(scheduled.len(), 2, "{runs:?}");
    for r in &scheduled {
        let log = std::fs::read_to_string(r.join("controller.log")).unwrap();
        assert!(log.contains("schedule moved a lever"), "{log}");
    }
    // Rendered again from the finished runs, without running anything: the same rows.
    run_experiment(&args(&["--report-only"]));
    assert_eq!(csv_rows(&dir.path().join("out/headroom.csv")), rows);
}
