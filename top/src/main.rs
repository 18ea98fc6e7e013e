//! `astrea-top`, reached as `astrea top`: a live, read-only terminal view of a running ASTREA
//! system (an `astrea run`, a bare controller, or one run of an experiment, by its prefix).
//!
//! It is one more subscriber of the four services (telemetry, heartbeats, episode summaries,
//! α decisions), with the services' own safe-overflow settings, so it can never slow the
//! controller: a slow `top` loses its oldest samples, not the controller's time. It may start
//! before the system (it opens or creates the services with the system's settings and waits),
//! keeps its subscriptions across a restart of either process, and on `q`, Esc, Ctrl-C or
//! SIGTERM leaves the terminal as it found it. `--once --json` prints one snapshot and exits.
#![deny(missing_docs)]

mod state;
mod ui;

use std::io::Write as _;
use std::process::ExitCode;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use iceoryx2::prelude::*;
use ipc_types::services::{ALPHA, EPISODE_SUMMARY, FULL_BUFFER, HEARTBEAT, TELEMETRY};
use ipc_types::{Inbox, ServiceNames};
use ratatui::crossterm::event::{self, Event, KeyCode, KeyModifiers};

use crate::state::State;

/// A live view of a running ASTREA system: cores, sensors against the limit, the episode, α
/// and the supervisor's decisions, both processes' heartbeats. Read-only.
#[derive(Debug, Parser)]
#[command(name = "astrea top", version, about, long_about)]
struct Cli {
    /// The services' prefix of the system to watch (`--prefix` of its binaries; an
    /// experiment's run logs its prefix).
    #[arg(long, default_value = "astrea", env = "ASTREA_PREFIX")]
    prefix: String,
    /// Print one snapshot as JSON once the controller's telemetry has arrived, and exit.
    #[arg(long)]
    once: bool,
    /// With --once: JSON (the only format for now; kept for scripts that say so).
    #[arg(long, requires = "once")]
    json: bool,
    /// With --once: give up (exit 3) when no telemetry arrives within this many seconds
    /// (0 to 86400).
    #[arg(long, default_value_t = 30.0, value_parser = seconds)]
    wait_s: f64,
    /// With --once: after the first telemetry, keep collecting for this many seconds (so that
    /// heartbeats and decisions are in the snapshot too; 0 to 86400).
    #[arg(long, default_value_t = 1.0, value_parser = seconds)]
    settle_s: f64,
    /// A process whose last heartbeat is older than this is shown as stale, s (the launcher's
    /// default heartbeat_timeout_s; above 0, at most 86400).
    #[arg(long, default_value_t = 5.0, value_parser = positive_seconds)]
    stale_s: f64,
    /// The supervisor's window, minutes, if known (used to re-derive why the controller
    /// rejected a decision, as the controller's own check does; a positive number).
    #[arg(long, value_parser = positive_minutes)]
    window_min: Option<f64>,
    /// Refresh interval of the screen, ms (10 to 60000).
    #[arg(long, default_value_t = 200, value_parser = clap::value_parser!(u64).range(10..=60_000))]
    refresh_ms: u64,
}

/// The longest wait, settle or staleness `astrea top` takes, s (a day): more is a typo, and
/// `Duration` cannot hold every `f64`.
const MAX_SECONDS: f64 = 86_400.0;

/// A number of seconds, 0 to [`MAX_SECONDS`] (clap's value parser: a bad one is exit 2).
fn seconds(s: &str) -> Result<f64, String> {
    let v: f64 = s
        .trim()
        .parse()
        .map_err(|_| format!("{s:?} is not a number of seconds"))?;
    if !(0.0..=MAX_SECONDS).contains(&v) {
        return Err(format!(
            "{s} is not a number of seconds from 0 to {MAX_SECONDS} (a day)"
        ));
    }
    Ok(v)
}

/// A number of seconds above 0, at most [`MAX_SECONDS`].
fn positive_seconds(s: &str) -> Result<f64, String> {
    let v = seconds(s)?;
    if v > 0.0 {
        Ok(v)
    } else {
        Err(format!(
            "{s} is not a number of seconds above 0 and at most {MAX_SECONDS} (a day)"
        ))
    }
}

/// A finite number of minutes above 0.
fn positive_minutes(s: &str) -> Result<f64, String> {
    match s.trim().parse::<f64>() {
        Ok(v) if v.is_finite() && v > 0.0 => Ok(v),
        _ => Err(format!("{s:?} is not a positive number of minutes")),
    }
}

/// The four subscriptions.
struct Inboxes {
    telemetry: Inbox<ipc_types::Telemetry>,
    heartbeat: Inbox<ipc_types::Heartbeat>,
    summary: Inbox<ipc_types::EpisodeSummary>,
    alpha: Inbox<ipc_types::LeverDecision>,
}

impl Inboxes {
    fn open(node: &Node<ipc::Service>, names: &ServiceNames) -> anyhow::Result<Inboxes> {
        Ok(Inboxes {
            telemetry: TELEMETRY.inbox(node, names, FULL_BUFFER)?,
            heartbeat: HEARTBEAT.inbox(node, names, FULL_BUFFER)?,
            summary: EPISODE_SUMMARY.inbox(node, names, FULL_BUFFER)?,
            alpha: ALPHA.inbox(node, names, FULL_BUFFER)?,
        })
    }

    /// Drains every inbox into `state`; returns whether telemetry arrived.
    fn drain(&mut self, state: &mut State, now_wall_s: f64) -> anyhow::Result<bool> {
        let mut telemetry = false;
        // Decisions first: a decision and the telemetry that settles it may arrive together.
        while let Some(d) = self.alpha.receive()? {
            state.decision(&d);
        }
        while let Some(h) = self.heartbeat.receive()? {
            state.heartbeat(&h, now_wall_s);
        }
        while let Some(s) = self.summary.receive()? {
            state.summary(&s);
        }
        while let Some(t) = self.telemetry.receive()? {
            state.telemetry(&t);
            telemetry = true;
        }
        Ok(telemetry)
    }
}

fn once(
    cli: &Cli,
    inboxes: &mut Inboxes,
    state: &mut State,
    started: Instant,
) -> anyhow::Result<ExitCode> {
    let deadline = started + Duration::from_secs_f64(cli.wait_s);
    let mut first: Option<Instant> = None;
    loop {
        let now = started.elapsed().as_secs_f64();
        if inboxes.drain(state, now)? && first.is_none() {
            first = Some(Instant::now());
        }
        match first {
            Some(t) if t.elapsed().as_secs_f64() >= cli.settle_s => break,
            None if Instant::now() > deadline => {
                eprintln!(
                    "astrea top: no telemetry on prefix {:?} within {} s: is a controller running with --prefix {}?",
                    cli.prefix, cli.wait_s, cli.prefix
                );
                return Ok(ExitCode::from(3));
            }
            _ => std::thread::sleep(Duration::from_millis(20)),
        }
    }
    let snap = state.snapshot(started.elapsed().as_secs_f64());
    let mut out = std::io::stdout().lock();
    serde_json::to_writer_pretty(&mut out, &snap)?;
    writeln!(out)?;
    Ok(ExitCode::SUCCESS)
}

fn live(
    cli: &Cli,
    inboxes: &mut Inboxes,
    state: &mut State,
    started: Instant,
) -> anyhow::Result<ExitCode> {
    let stop = Arc::new(AtomicBool::new(false));
    for sig in [signal_hook::consts::SIGTERM, signal_hook::consts::SIGHUP] {
        signal_hook::flag::register(sig, Arc::clone(&stop))
            .context("installing signal handlers")?;
    }
    let mut terminal = ratatui::try_init().map_err(|e| {
        ipc_types::exit::unavailable(format!(
            "astrea top draws on a terminal and found none ({e}): run it in one, or pass \
             --once for a JSON snapshot"
        ))
    })?;
    let result = (|| -> anyhow::Result<()> {
        while !stop.load(Ordering::Relaxed) {
            inboxes.drain(state, started.elapsed().as_secs_f64())?;
            let snap = state.snapshot(started.elapsed().as_secs_f64());
            terminal.draw(|f| ui::draw(f, &snap))?;
            if event::poll(Duration::from_millis(cli.refresh_ms))?
                && let Event::Key(k) = event::read()?
            {
                let ctrl_c =
                    k.code == KeyCode::Char('c') && k.modifiers.contains(KeyModifiers::CONTROL);
                if ctrl_c || matches!(k.code, KeyCode::Char('q') | KeyCode::Esc) {
                    break;
                }
            }
        }
        Ok(())
    })();
    ratatui::restore();
    result?;
    Ok(ExitCode::SUCCESS)
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    iceoryx2::prelude::set_log_level_from_env_or(iceoryx2::prelude::LogLevel::Error);
    let run = || -> anyhow::Result<ExitCode> {
        let names = ipc_types::exit::Classify::usage(ServiceNames::new(&cli.prefix))?;
        let node = NodeBuilder::new()
            .create::<ipc::Service>()
            .context("cannot create the iceoryx2 node (is /dev/shm writable?)")?;
        let mut inboxes = Inboxes::open(&node, &names)?;
        let mut state = State::new(
            &cli.prefix,
            cli.stale_s,
            (0.01, 1.0),
            cli.window_min.map(|w| w * 60.0),
        );
        let started = Instant::now();
        if cli.once {
            once(&cli, &mut inboxes, &mut state, started)
        } else {
            live(&cli, &mut inboxes, &mut state, started)
        }
    };
    ipc_types::exit::finish("astrea top", run())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(args: &[&str]) -> Result<Cli, clap::Error> {
        Cli::try_parse_from(std::iter::once("astrea-top").chain(args.iter().copied()))
    }

    /// Regression: `--wait-s nan`, `inf` or `1e20` panicked in `Duration::from_secs_f64`
    /// (exit 101), and `--settle-s nan` never ended `--once`.
    #[test]
    fn non_finite_negative_or_absurd_seconds_are_a_usage_error() {
        for flag in ["--wait-s", "--settle-s", "--stale-s"] {
            for bad in [
                "nan", "NaN", "inf", "-inf", "1e20", "1e300", "-1", "86401", "x",
            ] {
                let e = parse(&["--once", &format!("{flag}={bad}")]).unwrap_err();
                assert_eq!(e.exit_code(), 2, "{flag} {bad}");
                assert!(e.to_string().contains(flag), "{flag} {bad}: {e}");
            }
        }
        for bad in ["0", "9", "60001"] {
            let e = parse(&[&format!("--refresh-ms={bad}")]).unwrap_err();
            assert_eq!(
                e.exit_code(),
                2,
                "--refresh-ms {bad}: a busy loop or a frozen screen"
            );
        }
        let e = parse(&["--stale-s", "0"]).unwrap_err();
        assert!(e.to_string().contains("above 0"), "{e}");
        for bad in ["nan", "inf", "0", "-5"] {
            let e = parse(&[&format!("--window-min={bad}")]).unwrap_err();
            assert_eq!(e.exit_code(), 2, "--window-min {bad}");
        }
    }

    #[test]
    fn sensible_seconds_are_taken() {
        let cli = parse(&["--once", "--wait-s", "0", "--settle-s", "86400"]).unwrap();
        assert_eq!((cli.wait_s, cli.settle_s), (0.0, 86_400.0));
        let cli = parse(&["--stale-s", "0.5", "--window-min", "60"]).unwrap();
        assert_eq!((cli.stale_s, cli.window_min), (0.5, Some(60.0)));
        let d = parse(&[]).unwrap();
        assert_eq!((d.wait_s, d.settle_s, d.stale_s), (30.0, 1.0, 5.0));
    }
}
