//! Running the runs: up to `jobs` at once, each as real processes (the controller, and for the
//! agentic arm the supervisor first) under its own iceoryx2 prefix, watched through their
//! telemetry and heartbeats; a progress bar per run; every child stopped and reaped on a signal.

use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::prelude::*;
use indicatif::{MultiProgress, ProgressBar, ProgressDrawTarget, ProgressStyle};
use ipc_types::exit::Classify;
use ipc_types::services::{FULL_BUFFER, HEARTBEAT, TELEMETRY};
use ipc_types::{Heartbeat, Inbox, ProcessRole, ProcessState, ServiceNames, Telemetry};
use tracing::{info, warn};

use crate::claim::Claim;
use crate::spec::{self, Arm, RunKey, RunSpec, SupervisorKind};
use launcher::child::{ManagedChild, sibling};

/// How long a supervisor may take to load its model and beat `Running`.
const SUPERVISOR_START: Duration = Duration::from_secs(300);
/// How long a child gets between SIGTERM and SIGKILL.
const GRACE: Duration = Duration::from_secs(15);

/// What became of a run.
#[derive(Debug, Clone, PartialEq)]
pub enum Outcome {
    /// Finished earlier, found in the store.
    Found,
    /// Finished now.
    Done,
    /// Stopped by a signal; it will be run again next time.
    Interrupted,
    /// Failed, with the reason.
    Failed(String),
    /// Another live task holds its claim (see [`crate::claim`]); not run here.
    Claimed,
}

/// Whether `spec` finished earlier: its key matches and `run.json` says completed.
pub fn finished(spec: &RunSpec) -> bool {
    let key_ok = std::fs::read_to_string(spec.dir.join("key.json"))
        .ok()
        .and_then(|t| serde_json::from_str::<RunKey>(&t).ok())
        .is_some_and(|k| k == spec.key);
    key_ok && run_record::is_completed(&spec.dir)
}

enum Phase {
    /// The supervisor is loading; the controller starts once it beats `Running`.
    WaitingForSupervisor { since: Instant },
    /// The controller runs.
    Running,
}

struct Active {
    /// Held while the run is running here; released when it is dropped.
    claim: Claim,
    spec: RunSpec,
    phase: Phase,
    names: ServiceNames,
    supervisor: Option<ManagedChild>,
    controller: Option<ManagedChild>,
    telemetry: Inbox<Telemetry>,
    heartbeats: Inbox<Heartbeat>,
    bar: ProgressBar,
    mission_s: f64,
    violations: u64,
}

fn tail(path: &Path, lines: usize) -> String {
    let text = std::fs::read_to_string(path).unwrap_or_default();
    let v: Vec<&str> = text.lines().collect();
    v[v.len().saturating_sub(lines)..].join("\n")
}

fn args(v: &[&str]) -> Vec<String> {
    v.iter().map(|s| (*s).to_owned()).collect()
}

/// Exit code when interrupted (the finished runs are kept).
pub const EXIT_INTERRUPTED: u8 = 130;

/// The run store next to an output directory (`<out>/../runs`), unless one is given.
pub fn runs_dir_for(out: &Path, given: Option<&Path>) -> PathBuf {
    given.map_or_else(
        || {
            out.parent()
                .map_or_else(|| PathBuf::from("runs"), |p| p.join("runs"))
        },
        Path::to_path_buf,
    )
}

/// What a batch of runs came to.
#[derive(Debug)]
pub struct Batch {
    /// One outcome per spec, in order.
    pub outcomes: Vec<Outcome>,
    /// Whether SIGINT or SIGTERM arrived.
    pub stopped: bool,
}

impl Batch {
    /// Whether spec `i` finished (now or earlier).
    pub fn finished(&self, i: usize) -> bool {
        matches!(self.outcomes[i], Outcome::Found | Outcome::Done)
    }

    /// Prints the failures (labelled by `label`) and returns the exit code: 130 interrupted, 1
    /// a run failed, 0.
    pub fn report_and_exit_code(&self, label: impl Fn(usize) -> String) -> ExitCode {
        let mut failed = false;
        for (i, o) in self.outcomes.iter().enumerate() {
            if let Outcome::Failed(e) = o {
                eprintln!("run {} failed: {e}", label(i));
                failed = true;
            }
        }
        let held = self
            .outcomes
            .iter()
            .filter(|o| **o == Outcome::Claimed)
            .count();
        if held > 0 {
            eprintln!("{held} run(s) are being run by another live task: not run here");
        }
        if self.stopped || self.outcomes.contains(&Outcome::Interrupted) {
            eprintln!("interrupted: run the same command again to resume (finished runs are kept)");
            ExitCode::from(EXIT_INTERRUPTED)
        } else if failed {
            ExitCode::FAILURE
        } else {
            ExitCode::SUCCESS
        }
    }
}

/// That `d` is a directory this process may write in, or can be made: its nearest existing
/// ancestor (the working directory for a relative path) is a directory it may write in.
/// Nothing is created.
fn check_creatable(d: &Path) -> anyhow::Result<()> {
    use nix::unistd::{AccessFlags, access};
    let at = launcher::config::nearest_existing(d);
    anyhow::ensure!(
        at.is_dir(),
        "cannot create {}: {} is not a directory",
        d.display(),
        at.display()
    );
    access(at, AccessFlags::W_OK | AccessFlags::X_OK).with_context(|| {
        format!(
            "cannot write in {}: {} is not writable",
            d.display(),
            at.display()
        )
    })?;
    Ok(())
}

/// Creates the output directory `d` (exit 3, unavailable, when it cannot be: a file in the
/// way, no permission), as every command that writes a report does.
pub fn create_out(d: &Path) -> anyhow::Result<()> {
    check_creatable(d).unavailable()?;
    std::fs::create_dir_all(d)
        .with_context(|| format!("cannot create {}", d.display()))
        .unavailable()
}

/// Creates `dirs` (exit 3 if one cannot be), stops on SIGINT/SIGTERM (the runs under way are stopped, finished ones
/// kept), and runs `specs`, `jobs` at once (default: the number of cores).
pub fn run_batch(
    model: Option<&Path>,
    specs: &[RunSpec],
    jobs: Option<u64>,
    dirs: &[&Path],
) -> anyhow::Result<Batch> {
    // Every directory checked before any is made, so that a bad one leaves no other behind.
    for d in dirs {
        check_creatable(d).unavailable()?;
    }
    for d in dirs {
        std::fs::create_dir_all(d)
            .with_context(|| format!("cannot create {}", d.display()))
            .unavailable()?;
    }
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGINT, signal_hook::consts::SIGTERM] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("cannot install the SIGINT/SIGTERM handlers")?;
    }
    let jobs = jobs.map_or_else(
        || std::thread::available_parallelism().map_or(1, usize::from),
        |j| j as usize,
    );
    info!(runs = specs.len(), jobs, "runs");
    let outcomes = execute(model, specs, jobs, &stop)?;
    Ok(Batch {
        outcomes,
        stopped: stop.load(Ordering::Relaxed),
    })
}

/// Runs every spec that has not finished, `jobs` at a time, until all are done or `stop` is
/// set. Returns each spec's outcome, in the order given.
pub fn execute(
    model: Option<&Path>,
    specs: &[RunSpec],
    jobs: usize,
    stop: &AtomicBool,
) -> anyhow::Result<Vec<Outcome>> {
    let (mut runner, todo) = Runner::new(model, specs)?;
    let mut queue = todo.into_iter();
    loop {
        // Start runs while there are free slots.
        while runner.active.len() < jobs.max(1) && !stop.load(Ordering::Relaxed) {
            let Some(i) = queue.next() else { break };
            runner.start(i);
        }
        if runner.active.is_empty() {
            break;
        }
        if stop.load(Ordering::Relaxed) {
            runner.interrupt_all();
            break;
        }
        std::thread::sleep(Duration::from_millis(50));
        runner.poll_all();
    }
    Ok(runner.finish())
}

/// The runs of one [`execute`]: what each spec came to, the runs under way and their progress
/// bars.
struct Runner<'a> {
    model: Option<&'a Path>,
    specs: &'a [RunSpec],
    node: Node<ipc::Service>,
    controller_bin: PathBuf,
    /// Only when a spec is agentic.
    supervisor_bin: Option<PathBuf>,
    multi: MultiProgress,
    /// Runs over, of those to do.
    overall: ProgressBar,
    /// The style of each run's own bar.
    style: ProgressStyle,
    /// Each spec's outcome, once it has one.
    outcomes: Vec<Option<Outcome>>,
    /// The runs under way, with their spec's index.
    active: Vec<(usize, Active)>,
}

impl<'a> Runner<'a> {
    /// Finds the children's binaries, opens the iceoryx2 node and the progress bars; returns
    /// the runner, with the specs found finished earlier marked so, and the indices of the
    /// others, to do.
    fn new(model: Option<&'a Path>, specs: &'a [RunSpec]) -> anyhow::Result<(Self, Vec<usize>)> {
        let controller_bin = sibling("rl-controller")?;
        let supervisor_bin = if specs.iter().any(|s| s.key.arm == Arm::Agentic) {
            Some(sibling("llm-supervisor")?)
        } else {
            None
        };
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .context("cannot create the iceoryx2 node (is /dev/shm writable?)")?;
        let multi = MultiProgress::with_draw_target(ProgressDrawTarget::stderr());
        let outcomes: Vec<Option<Outcome>> = specs
            .iter()
            .map(|s| finished(s).then_some(Outcome::Found))
            .collect();
        let todo: Vec<usize> = (0..specs.len())
            .filter(|&i| outcomes[i].is_none())
            .collect();
        for (i, s) in specs.iter().enumerate() {
            if outcomes[i].is_some() {
                multi.suspend(
                    || info!(run = %s.label(), dir = %s.dir.display(), "finished earlier: skipped"),
                );
            }
        }
        let overall = multi.add(ProgressBar::new(todo.len() as u64));
        overall.set_style(ProgressStyle::with_template(
            "runs {pos}/{len} finished [{elapsed_precise}]",
        )?);
        let style =
            ProgressStyle::with_template("{prefix:28} {bar:30} {msg} [{elapsed_precise} < {eta}]")?;
        let runner = Runner {
            model,
            specs,
            node,
            controller_bin,
            supervisor_bin,
            multi,
            overall,
            style,
            outcomes,
            active: Vec::new(),
        };
        Ok((runner, todo))
    }

    /// Starts spec `i`: it runs (with its bar), or is held by another task, finished meanwhile
    /// or failed to start.
    fn start(&mut self, i: usize) {
        let spec = &self.specs[i];
        let prefix = format!("astrea-exp-{}-{i}", std::process::id());
        let started = start(
            self.model,
            spec,
            &prefix,
            &self.node,
            &self.controller_bin,
            self.supervisor_bin.as_deref(),
        );
        match started {
            Ok(Started::Held) => {
                self.multi.suspend(|| info!(run = %spec.label(), dir = %spec.dir.display(), "claimed by another live task: skipped"));
                self.outcomes[i] = Some(Outcome::Claimed);
            }
            Ok(Started::Finished) => self.outcomes[i] = Some(Outcome::Found),
            Ok(Started::Running(a)) => {
                let mut a = *a;
                let total_s = spec.key.hours * 3600.0;
                a.bar = self
                    .multi
                    .insert_before(&self.overall, ProgressBar::new(total_s as u64));
                a.bar.set_style(self.style.clone());
                a.bar.set_prefix(spec.label());
                a.bar.set_message(format!("0/{} h", spec.key.hours));
                self.multi.suspend(
                    || info!(run = %spec.label(), dir = %spec.dir.display(), "run started"),
                );
                self.active.push((i, a));
            }
            Err(e) => {
                self.multi.suspend(
                    || warn!(run = %spec.label(), error = %ipc_types::exit::message(&e), "run could not start"),
                );
                self.outcomes[i] = Some(Outcome::Failed(ipc_types::exit::message(&e)));
            }
        }
    }

    /// Looks at every run under way once; those that are over leave, their children stopped.
    fn poll_all(&mut self) {
        let mut k = 0;
        while k < self.active.len() {
            let (_, a) = &mut self.active[k];
            a.claim.refresh();
            match poll(a, &self.controller_bin) {
                Ok(None) => k += 1,
                Ok(Some(outcome)) => {
                    let (i, a) = self.active.swap_remove(k);
                    self.over(i, a, outcome);
                }
                Err(e) => {
                    let (i, a) = self.active.swap_remove(k);
                    a.bar.abandon_with_message("failed");
                    self.multi.suspend(
                        || warn!(run = %a.spec.label(), error = %ipc_types::exit::message(&e), "run failed"),
                    );
                    stop_children(a);
                    self.outcomes[i] = Some(Outcome::Failed(ipc_types::exit::message(&e)));
                }
            }
        }
    }

    /// Spec `i`'s run `a` is over with `outcome`.
    fn over(&mut self, i: usize, a: Active, outcome: Outcome) {
        match &outcome {
            Outcome::Done => {
                a.bar
                    .finish_with_message(format!("done, {} violations", a.violations));
                self.multi.suspend(
                    || info!(run = %a.spec.label(), violations = a.violations, "run finished"),
                );
            }
            other => {
                a.bar.abandon_with_message(format!("{other:?}"));
                self.multi.suspend(
                    || warn!(run = %a.spec.label(), outcome = ?other, "run did not finish"),
                );
            }
        }
        self.overall.inc(1);
        stop_children(a);
        self.outcomes[i] = Some(outcome);
    }

    /// Stops every run under way (on a signal): they will be run again next time.
    fn interrupt_all(&mut self) {
        for (i, a) in self.active.drain(..) {
            a.bar.abandon_with_message("interrupted");
            stop_children(a);
            self.outcomes[i] = Some(Outcome::Interrupted);
        }
    }

    /// Each spec's outcome; one that never started was interrupted.
    fn finish(self) -> Vec<Outcome> {
        self.overall.finish_and_clear();
        self.outcomes
            .into_iter()
            .map(|o| o.unwrap_or(Outcome::Interrupted))
            .collect()
    }
}

/// What starting a run came to.
enum Started {
    /// It runs.
    Running(Box<Active>),
    /// Another live task holds it.
    Held,
    /// It finished meanwhile.
    Finished,
}

fn start(
    model: Option<&Path>,
    spec: &RunSpec,
    prefix: &str,
    node: &Node<ipc::Service>,
    controller_bin: &Path,
    supervisor_bin: Option<&Path>,
) -> anyhow::Result<Started> {
    let Some(claim) = Claim::acquire(&spec.dir)? else {
        return Ok(Started::Held);
    };
    if finished(spec) {
        // Finished by another task since this one looked.
        return Ok(Started::Finished);
    }
    // What an unfinished earlier attempt left (a killed task's recording) goes; the claim stays.
    for entry in std::fs::read_dir(&spec.dir)
        .with_context(|| format!("cannot read {}", spec.dir.display()))?
    {
        let path = entry?.path();
        if path
            .file_name()
            .is_some_and(|n| n == crate::claim::CLAIM_JSON)
        {
            continue;
        }
        let removed = if path.is_dir() {
            std::fs::remove_dir_all(&path)
        } else {
            std::fs::remove_file(&path)
        };
        removed.with_context(|| format!("cannot clear the unfinished run {}", path.display()))?;
    }
    std::fs::write(
        spec.dir.join("key.json"),
        serde_json::to_string_pretty(&spec.key)? + "\n",
    )
    .context("writing key.json")?;
    let names = ServiceNames::new(prefix)?;
    let telemetry = TELEMETRY.inbox(node, &names, FULL_BUFFER)?;
    let heartbeats = HEARTBEAT.inbox(node, &names, FULL_BUFFER)?;
    let mut a = Active {
        claim,
        spec: spec.clone(),
        phase: Phase::Running,
        names,
        supervisor: None,
        controller: None,
        telemetry,
        heartbeats,
        bar: ProgressBar::hidden(),
        mission_s: 0.0,
        violations: 0,
    };
    match (spec.key.arm, spec.key.supervisor, supervisor_bin) {
        (Arm::Agentic, Some(kind), Some(bin)) => {
            let mut v = args(&["--prefix", prefix, "--log-format", "json"]);
            v.extend(supervisor_args(spec, kind, model)?.to_argv());
            a.supervisor = Some(ManagedChild::spawn(
                "llm-supervisor",
                bin,
                &v,
                &spec.dir.join("supervisor.log"),
            )?);
            a.phase = Phase::WaitingForSupervisor {
                since: Instant::now(),
            };
        }
        _ => a.controller = Some(spawn_controller(spec, &a.names, controller_bin)?),
    }
    Ok(Started::Running(Box::new(a)))
}

/// The supervisor's settings for an agentic run of `kind` (`model`: the GGUF file of `llm`).
pub fn supervisor_args(
    spec: &RunSpec,
    kind: SupervisorKind,
    model: Option<&Path>,
) -> anyhow::Result<child_args::SupervisorArgs> {
    Ok(child_args::SupervisorArgs {
        backend: kind.backend(),
        lever: spec.key.lever.unwrap_or(child_args::Lever::Alpha),
        window_min: spec
            .key
            .window_min
            .context("an agentic run's key names its window")?,
        model: match kind {
            SupervisorKind::Llm => Some(
                model
                    .context("the llm supervisor needs --model")?
                    .to_path_buf(),
            ),
            _ => None,
        },
        threads: 1,
        seed: u32::try_from(spec.key.seed)
            .context("the supervisor's sampler takes a seed below 2³²")?,
        ..child_args::SupervisorArgs::default()
    })
}

/// The controller's settings for a run: its key, as the controller's own
/// [`child_args::ControllerArgs`] (`procedure`: the `[procedure]` file of a non-v1 key).
pub fn controller_args(
    spec: &RunSpec,
    procedure: Option<PathBuf>,
) -> anyhow::Result<child_args::ControllerArgs> {
    let k = &spec.key;
    let mut c = child_args::ControllerArgs {
        plant: child_args::PlantKind::Sim,
        scenario: k.plant,
        speed: k.speed,
        hours: Some(k.hours),
        seed: k.seed,
        record: Some(spec.dir.clone()),
        config: procedure,
        alpha_semantics: k.alpha_semantics,
        kernels: k.kernels.unwrap_or(child_args::Kernels::Portable),
        learner: k.learner,
        ..child_args::ControllerArgs::default()
    };
    if k.arm == Arm::Agentic {
        c.mode = child_args::Mode::Supervised;
        c.latency = k
            .latency
            .context("an agentic run's key names its latency model")?;
        c.window_min = Some(
            k.window_min
                .context("an agentic run's key names its window")?,
        );
    }
    Ok(c)
}

fn spawn_controller(
    spec: &RunSpec,
    names: &ServiceNames,
    bin: &Path,
) -> anyhow::Result<ManagedChild> {
    let procedure = (!spec.key.procedure.is_v1() || !spec.key.schedule.is_empty())
        .then(|| -> anyhow::Result<PathBuf> {
            std::fs::create_dir_all(&spec.dir)?;
            let path = spec.dir.join("procedure.toml");
            std::fs::write(
                &path,
                spec::controller_toml(&spec.key.procedure, &spec.key.schedule),
            )
            .with_context(|| format!("cannot write {}", path.display()))?;
            Ok(path)
        })
        .transpose()?;
    let mut v = args(&["--prefix", names.prefix(), "--log-format", "json"]);
    v.extend(controller_args(spec, procedure)?.to_argv());
    Ok(ManagedChild::spawn(
        "rl-controller",
        bin,
        &v,
        &spec.dir.join("controller.log"),
    )?)
}

/// One look at a run: `Some(outcome)` when it is over.
fn poll(a: &mut Active, controller_bin: &Path) -> anyhow::Result<Option<Outcome>> {
    if let Some(s) = a.supervisor.as_mut()
        && let Some(status) = s.try_wait()?
    {
        let log = a.spec.dir.join("supervisor.log");
        return Ok(Some(Outcome::Failed(format!(
            "the supervisor exited ({status}) during the run; its log {} ends with:\n{}",
            log.display(),
            tail(&log, 5)
        ))));
    }
    let mut supervisor_running = false;
    while let Some(hb) = a.heartbeats.receive()? {
        if hb.role() == Some(ProcessRole::Supervisor)
            && matches!(hb.state(), Some(ProcessState::Running | ProcessState::Busy))
        {
            supervisor_running = true;
        }
    }
    if let Phase::WaitingForSupervisor { since } = a.phase {
        if supervisor_running {
            a.controller = Some(spawn_controller(&a.spec, &a.names, controller_bin)?);
            a.phase = Phase::Running;
        } else if since.elapsed() > SUPERVISOR_START {
            anyhow::bail!(
                "the supervisor did not start within {} s (log: {})",
                SUPERVISOR_START.as_secs(),
                a.spec.dir.join("supervisor.log").display()
            );
        }
        return Ok(None);
    }
    while let Some(t) = a.telemetry.receive()? {
        a.mission_s = t.mission_time_s;
        a.violations = t.counters.violations;
    }
    a.bar.set_position(a.mission_s as u64);
    a.bar.set_message(format!(
        "{:.1}/{} h, {} violations",
        a.mission_s / 3600.0,
        a.spec.key.hours,
        a.violations
    ));
    let Some(c) = a.controller.as_mut() else {
        return Ok(None);
    };
    let Some(status) = c.try_wait()? else {
        return Ok(None);
    };
    let log = a.spec.dir.join("controller.log");
    if !status.success() {
        return Ok(Some(Outcome::Failed(format!(
            "the controller exited ({status}); its log {} ends with:\n{}",
            log.display(),
            tail(&log, 5)
        ))));
    }
    if finished(&a.spec) {
        Ok(Some(Outcome::Done))
    } else {
        Ok(Some(Outcome::Interrupted))
    }
}

fn stop_children(a: Active) {
    for child in [a.controller, a.supervisor].into_iter().flatten() {
        let name = child.name().to_owned();
        match child.stop(GRACE) {
            Ok((_, true)) => warn!(child = name, "did not stop on SIGTERM: killed"),
            Ok(_) => {}
            Err(e) => warn!(child = name, error = %e, "could not be stopped"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Regression: compare, family, sweep report, learners and sweep slurm made their output
    /// directory themselves, and a file in its way was 1, not 3.
    #[test]
    fn an_output_directory_a_file_is_in_the_way_of_is_unavailable() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("out");
        std::fs::write(&file, "").unwrap();
        for d in [file.clone(), file.join("below")] {
            let e = create_out(&d).unwrap_err();
            assert_eq!(
                ipc_types::exit::code_of(&e),
                ipc_types::exit::UNAVAILABLE,
                "{e:#}"
            );
            assert!(format!("{e:#}").contains("is not a directory"), "{e:#}");
        }
        let fresh = dir.path().join("a/b");
        create_out(&fresh).unwrap();
        assert!(fresh.is_dir());
    }
}
