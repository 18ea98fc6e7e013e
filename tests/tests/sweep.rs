//! `astrea sweep` end to end: a tiny grid (ISS short cycle, two windows, two seeds, the mock
//! supervisor, 0.4 simulated hours per run) run on this machine with an interruption and a
//! resume, and the same kind of grid through a private single-node Slurm (Debian's slurmctld,
//! slurmd and munged, each with its own configuration, state and sockets in a temporary
//! directory, on ports of their own) as a job array: `sweep report` sees every point, and a
//! resubmission submits nothing.
//!
//! The Slurm test needs root (slurmd launches the tasks as the submitting user) and the
//! packages `scripts/test-deps` installs (`make test` runs it); where either is missing it
//! fails and says which.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::Mutex;
use std::time::Duration;

use astrea_e2e::{bin, wait_until};
use nix::sys::signal::{Signal, kill};
use nix::unistd::Pid;

static ONE_AT_A_TIME: Mutex<()> = Mutex::new(());
const PATIENCE: Duration = Duration::from_secs(900);

fn spec(dir: &Path, name: &str) -> PathBuf {
    let path = dir.join(format!("{name}.toml"));
    std::fs::write(
        &path,
        format!(
            "name = \"{name}\"\n\
             [axes]\n\
             scenario = [\"iss-short\"]\n\
             supervisor = [\"mock\"]\n\
             hours = [0.4]\n\
             window_min = [12, 15]\n\
             latency = [\"fixed:0\"]\n\
             seeds = [3, 4]\n"
        ),
    )
    .unwrap();
    path
}

fn astrea(args: &[&str], env: &[(&str, &str)]) -> Output {
    Command::new(bin("astrea"))
        .args(args)
        .envs(env.iter().copied())
        .stdin(Stdio::null())
        .output()
        .unwrap()
}

fn ok(out: Output, what: &str) -> String {
    assert!(
        out.status.success(),
        "{what} failed ({}):\nstdout:\n{}\nstderr:\n{}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// The `(done, running, to do)` counts `sweep plan` prints.
fn counts(spec: &Path) -> (usize, usize, usize) {
    let text = ok(
        astrea(&["sweep", "plan", &spec.to_string_lossy()], &[]),
        "sweep plan",
    );
    let line = text
        .lines()
        .find(|l| l.contains(" done, "))
        .unwrap_or_else(|| panic!("no summary line in:\n{text}"));
    let n: Vec<usize> = line
        .split(|c: char| !c.is_ascii_digit())
        .filter(|s| !s.is_empty())
        .take(3)
        .map(|s| s.parse().unwrap())
        .collect();
    (n[0], n[1], n[2])
}

fn report_points(spec: &Path, out: &Path) -> Vec<csv::StringRecord> {
    ok(
        astrea(
            &[
                "sweep",
                "report",
                &spec.to_string_lossy(),
                "--out",
                &out.to_string_lossy(),
            ],
            &[],
        ),
        "sweep report",
    );
    for f in [
        "report.md",
        "cells.csv",
        "heatmap_violations_0.png",
        "window_violations_0.svg",
    ] {
        assert!(out.join(f).is_file(), "sweep report wrote no {f}");
    }
    tables_are_rectangular(&std::fs::read_to_string(out.join("report.md")).unwrap());
    let mut r = csv::Reader::from_path(out.join("points.csv")).unwrap();
    r.records().map(Result::unwrap).collect()
}

/// Every Markdown table of `md` has as many cells in each row as in its header (a `|` inside a
/// cell's text would add columns and break the table), and there is at least one table row.
fn tables_are_rectangular(md: &str) {
    let mut header: Option<(usize, &str)> = None;
    let mut rows = 0;
    for line in md.lines() {
        if !line.starts_with('|') {
            header = None;
            continue;
        }
        let n = line.matches('|').count();
        match header {
            None => header = Some((n, line)),
            Some((h, head)) => {
                assert_eq!(n, h, "a row unlike its header {head:?}: {line:?}");
                rows += 1;
            }
        }
    }
    assert!(rows > 0, "the report has no table rows:\n{md}");
}

#[test]
#[expect(
    clippy::too_many_lines,
    reason = "one end-to-end scenario, read top to bottom as the steps it checks"
)]
fn an_interrupted_local_sweep_resumes_and_its_report_sees_every_point() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let spec = spec(tmp.path(), "local");
    // 2 windows × 2 seeds = 4 points: 4 agentic runs and the 2 baselines they share.
    assert_eq!(counts(&spec), (0, 0, 6));
    let plan = ok(
        astrea(&["sweep", "plan", &spec.to_string_lossy()], &[]),
        "sweep plan",
    );
    assert!(
        plan.contains("4 points → 6 runs (2 baseline, 4 agentic)"),
        "{plan}"
    );

    // Interrupt the first `sweep run` once a run has finished.
    let mut child = Command::new(bin("astrea"))
        .args(["sweep", "run", &spec.to_string_lossy(), "--jobs", "1"])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let runs = tmp.path().join("runs");
    wait_until(PATIENCE, "the first finished run", || {
        let done = std::fs::read_dir(&runs)
            .ok()?
            .filter_map(Result::ok)
            .filter(|e| e.path().join("run.json").is_file())
            .count();
        (done >= 1).then_some(())
    });
    kill(Pid::from_raw(child.id() as i32), Signal::SIGINT).unwrap();
    let status = wait_until(PATIENCE, "sweep run to stop", || child.try_wait().unwrap());
    assert_eq!(status.code(), Some(130), "an interrupted sweep exits 130");
    let (done, running, todo) = counts(&spec);
    assert!(
        (1..6).contains(&done) && running == 0,
        "{done} {running} {todo}"
    );
    assert!(
        !std::fs::read_dir(&runs)
            .unwrap()
            .any(|e| e.unwrap().path().join("claim.json").exists()),
        "an interrupted run released its claim"
    );

    // The same command resumes and does only the rest.
    let text = ok(
        astrea(
            &["sweep", "run", &spec.to_string_lossy(), "--jobs", "2"],
            &[],
        ),
        "sweep run (resume)",
    );
    assert!(text.contains("6 of 6 runs finished"), "{text}");
    assert_eq!(counts(&spec), (6, 0, 0));
    let points = report_points(&spec, &tmp.path().join("report"));
    assert_eq!(points.len(), 4);
    // The mock's decisions changed α, so no pair is the same run step for step.
    let identical = points.iter().filter(|r| &r[16] == "true").count();
    assert_eq!(identical, 0, "{points:?}");
    // And a run made by `astrea experiment` with the same settings is the sweep's run: found,
    // not run again.
    let exp = tmp.path().join("exp");
    let out = ok(
        astrea(
            &[
                "experiment",
                "--scenario",
                "iss-short",
                "--supervisor",
                "mock",
                "--hours",
                "0.4",
                "--window",
                "15",
                "--latency",
                "fixed:0",
                "--repetitions",
                "1",
                "--seed",
                "4",
                "--out",
                &exp.to_string_lossy(),
                "--runs-dir",
                &runs.to_string_lossy(),
            ],
            &[],
        ),
        "astrea experiment",
    );
    assert!(out.contains("2 of 2 runs finished (0 now)"), "{out}");
}

/// A free TCP port on this machine (bound and released).
fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

fn which(program: &str) -> Option<PathBuf> {
    std::env::var_os("PATH").and_then(|paths| {
        std::env::split_paths(&paths)
            .chain([PathBuf::from("/usr/sbin"), PathBuf::from("/sbin")])
            .map(|d| d.join(program))
            .find(|p| p.is_file())
    })
}

/// A private single-node Slurm: munged, slurmctld and slurmd in the foreground, with their own
/// files in `dir`. Dropping it stops them.
struct PrivateSlurm {
    conf: PathBuf,
    children: Vec<Child>,
}

impl PrivateSlurm {
    #[expect(
        clippy::too_many_lines,
        reason = "the private Slurm's configuration, written in the order its daemons read it"
    )]
    fn start(dir: &Path) -> PrivateSlurm {
        let missing: Vec<&str> = [
            "munged",
            "mungekey",
            "slurmctld",
            "slurmd",
            "sbatch",
            "sinfo",
        ]
        .into_iter()
        .filter(|p| which(p).is_none())
        .collect();
        assert!(
            missing.is_empty(),
            "the Slurm end-to-end test needs {} (Debian: munge slurmctld slurmd slurm-client); \
             `make test` installs them with scripts/test-deps",
            missing.join(", ")
        );
        assert!(
            std::os::unix::fs::MetadataExt::uid(&std::fs::metadata("/proc/self").unwrap()) == 0,
            "the Slurm end-to-end test must run as root: slurmd starts the array tasks as the \
             user who submits them, which needs root (CI runs as root)"
        );
        let munge = dir.join("munge");
        std::fs::create_dir_all(&munge).unwrap();
        for d in ["state", "spool", "log"] {
            std::fs::create_dir_all(dir.join(d)).unwrap();
        }
        let key = munge.join("munge.key");
        let st = Command::new(which("mungekey").unwrap())
            .args(["-c", "-k"])
            .arg(&key)
            .status()
            .unwrap();
        assert!(st.success(), "mungekey -c failed");
        let socket = munge.join("munge.sock");
        let mut children = Vec::new();
        children.push(
            Command::new(which("munged").unwrap())
                .arg("-F")
                .arg("-f")
                .arg(format!("--key-file={}", key.display()))
                .arg(format!("--socket={}", socket.display()))
                .arg(format!("--pid-file={}", munge.join("munged.pid").display()))
                .arg(format!("--log-file={}", munge.join("munged.log").display()))
                .arg(format!("--seed-file={}", munge.join("seed").display()))
                .stdin(Stdio::null())
                .stdout(Stdio::null())
                .stderr(Stdio::null())
                .spawn()
                .unwrap(),
        );
        wait_until(Duration::from_secs(30), "the munge socket", || {
            socket.exists().then_some(())
        });
        let host = astrea_lab_host();
        let d = dir.display();
        let conf = dir.join("slurm.conf");
        std::fs::write(
            &conf,
            format!(
                "ClusterName=astrea-test\nSlurmctldHost={host}\n\
                 SlurmctldPort={}\nSlurmdPort={}\n\
                 AuthType=auth/munge\nAuthInfo=socket={}\nCredType=cred/munge\n\
                 SlurmUser=root\nSlurmdUser=root\n\
                 StateSaveLocation={d}/state\nSlurmdSpoolDir={d}/spool\n\
                 SlurmctldPidFile={d}/slurmctld.pid\nSlurmdPidFile={d}/slurmd.pid\n\
                 SlurmctldLogFile={d}/log/slurmctld.log\nSlurmdLogFile={d}/log/slurmd.log\n\
                 ProctrackType=proctrack/linuxproc\nTaskPlugin=task/none\n\
                 JobAcctGatherType=jobacct_gather/none\nAccountingStorageType=accounting_storage/none\n\
                 SchedulerType=sched/builtin\nSelectType=select/cons_tres\nSelectTypeParameters=CR_CPU\n\
                 MpiDefault=none\nReturnToService=2\nInactiveLimit=0\nKillWait=5\nMinJobAge=600\n\
                 NodeName={host} CPUs=2 State=UNKNOWN\n\
                 PartitionName=astrea Nodes={host} Default=YES MaxTime=INFINITE State=UP\n",
                free_port(),
                free_port(),
                socket.display()
            ),
        )
        .unwrap();
        for daemon in ["slurmctld", "slurmd"] {
            let mut c = Command::new(which(daemon).unwrap());
            c.env("SLURM_CONF", &conf).arg("-D");
            if daemon == "slurmctld" {
                c.arg("-i");
            }
            children.push(
                c.stdin(Stdio::null())
                    .stdout(Stdio::null())
                    .stderr(Stdio::null())
                    .spawn()
                    .unwrap(),
            );
        }
        let slurm = PrivateSlurm { conf, children };
        wait_until(
            Duration::from_secs(120),
            "the Slurm node to be idle",
            || {
                let out = slurm
                    .command("sinfo")
                    .args(["-h", "-o", "%t"])
                    .output()
                    .ok()?;
                String::from_utf8_lossy(&out.stdout)
                    .contains("idle")
                    .then_some(())
            },
        );
        slurm
    }

    fn command(&self, program: &str) -> Command {
        let mut c = Command::new(which(program).unwrap_or_else(|| PathBuf::from(program)));
        c.env("SLURM_CONF", &self.conf);
        c
    }

    /// Jobs in the queue.
    fn queued(&self) -> usize {
        let out = self
            .command("squeue")
            .args(["-h", "-o", "%i"])
            .output()
            .unwrap();
        String::from_utf8_lossy(&out.stdout).lines().count()
    }
}

impl Drop for PrivateSlurm {
    fn drop(&mut self) {
        for c in self.children.iter_mut().rev() {
            let _ = kill(Pid::from_raw(c.id() as i32), Signal::SIGTERM);
            let _ = c.wait();
        }
    }
}

fn astrea_lab_host() -> String {
    std::fs::read_to_string("/proc/sys/kernel/hostname")
        .unwrap()
        .trim()
        .to_owned()
}

#[test]
fn a_sweep_runs_as_a_job_array_on_a_private_slurm_and_a_resubmission_runs_nothing() {
    let _one = ONE_AT_A_TIME.lock().unwrap_or_else(|e| e.into_inner());
    let tmp = tempfile::tempdir().unwrap();
    let slurm = PrivateSlurm::start(&tmp.path().join("slurm"));
    let spec = spec(tmp.path(), "cluster");
    let conf = slurm.conf.to_string_lossy().into_owned();
    let env = [("SLURM_CONF", conf.as_str())];
    // --dry-run writes the script and submits nothing.
    let dry = ok(
        astrea(
            &["sweep", "slurm", &spec.to_string_lossy(), "--dry-run"],
            &env,
        ),
        "sweep slurm --dry-run",
    );
    assert!(dry.contains("not submitted"), "{dry}");
    let script = std::fs::read_to_string(tmp.path().join("runs/slurm/cluster.sbatch")).unwrap();
    assert!(script.contains("#SBATCH --array=0-5\n"), "{script}");
    assert!(script.contains("#SBATCH --cpus-per-task=1\n"), "{script}");
    assert!(script.contains("sweep run-one"), "{script}");
    assert_eq!(slurm.queued(), 0);

    let sub = ok(
        astrea(&["sweep", "slurm", &spec.to_string_lossy()], &env),
        "sweep slurm",
    );
    assert!(sub.contains("submitted job"), "{sub}");
    wait_until(PATIENCE, "every array task to finish", || {
        (slurm.queued() == 0 && counts(&spec).0 == 6).then_some(())
    });
    let logs: Vec<PathBuf> = std::fs::read_dir(tmp.path().join("runs/slurm/logs"))
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    assert_eq!(logs.len(), 6, "one log per array task: {logs:?}");
    let points = report_points(&spec, &tmp.path().join("report"));
    assert_eq!(points.len(), 4);

    // Everything is done: a resubmission submits nothing and no task runs.
    let again = ok(
        astrea(&["sweep", "slurm", &spec.to_string_lossy()], &env),
        "sweep slurm (again)",
    );
    assert!(again.contains("nothing to submit"), "{again}");
    assert_eq!(slurm.queued(), 0);
    assert_eq!(
        std::fs::read_dir(tmp.path().join("runs/slurm/logs"))
            .unwrap()
            .count(),
        6
    );
    // A task asked to run a finished run leaves it alone (what a resubmitted task does).
    let one = astrea(
        &["sweep", "run-one", &spec.to_string_lossy(), "--index", "2"],
        &env,
    );
    let stderr = String::from_utf8_lossy(&one.stderr).into_owned();
    assert!(one.status.success(), "{stderr}");
    assert!(stderr.contains("finished earlier: skipped"), "{stderr}");
    assert_eq!(counts(&spec), (6, 0, 0));
}

/// What goes on an #SBATCH line can hold no blank (sbatch stops there): a --dir with a space is
/// refused (2) with nothing written, as is a time limit not in Slurm's forms, and the paths on
/// the script's command line are quoted for bash, so a spec under a directory with a space runs.
#[test]
fn a_slurm_script_quotes_its_paths_and_refuses_a_blank_on_an_sbatch_line() {
    let tmp = tempfile::tempdir().unwrap();
    let spaced = tmp.path().join("with space");
    std::fs::create_dir(&spaced).unwrap();
    let spec = spec(&spaced, "spaced");
    let dir = tmp.path().join("script");
    let args = |extra: &[&str]| -> Output {
        let mut a = vec!["sweep", "slurm", spec.to_str().unwrap(), "--dry-run"];
        a.extend_from_slice(extra);
        astrea(&a, &[])
    };
    let refused = args(&[]);
    let err = String::from_utf8_lossy(&refused.stderr);
    assert_eq!(refused.status.code(), Some(2), "{err}");
    assert!(
        err.contains("give --dir a directory whose path has no spaces"),
        "{err}"
    );
    assert!(!spaced.join("runs/slurm").exists());
    for bad in [
        &["--max-parallel", "0"][..],
        &["--partition", ""],
        &["--time", "2h"],
    ] {
        let out = args(&[&["--dir", dir.to_str().unwrap()], bad].concat());
        assert_eq!(out.status.code(), Some(2), "{bad:?}");
    }
    ok(
        args(&["--dir", dir.to_str().unwrap()]),
        "sweep slurm --dry-run --dir",
    );
    let script = std::fs::read_to_string(dir.join("spaced.sbatch")).unwrap();
    let quoted = format!("'{}'", spec.display());
    assert!(script.contains(&quoted), "{script}");
}
