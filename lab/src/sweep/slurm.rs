//! `astrea sweep slurm`: the unfinished runs of a sweep as one Slurm job array. One array task
//! is one run on one CPU; each calls `astrea-lab sweep run-one SPEC --index I`, which leaves a
//! finished run alone and steps back from one a live task holds, so resubmitting is safe. The
//! binaries, the model, the spec and the run store are named by absolute paths: on a cluster
//! they must sit on a file system every node mounts.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::process::{Command, ExitCode};

use anyhow::{Context, bail};

use super::{Common, DEFAULT_S_PER_SIM_HOUR, Status, Sweep};

/// Slurm's default `MaxArraySize`: array indices must stay below it.
pub const MAX_ARRAY_INDEX: usize = 1000;

/// `astrea sweep slurm` arguments.
#[derive(Debug, Clone, clap::Args)]
pub struct SlurmArgs {
    /// The spec and the run store.
    #[command(flatten)]
    pub common: Common,
    /// The partition (`#SBATCH --partition`; default: the cluster's default partition).
    #[arg(long)]
    pub partition: Option<String>,
    /// Time limit per task, in one of Slurm's forms: `M`, `M:S`, `H:M:S`, `D-H`, `D-H:M`,
    /// `D-H:M:S` (two fields are minutes and seconds, not hours and minutes; `0`, `-1`,
    /// `UNLIMITED` or `INFINITE`: no limit); default: twice the expected wall time of the
    /// longest run, at least 10 min.
    #[arg(long, value_parser = time_limit)]
    pub time: Option<String>,
    /// At most this many tasks at once (`--array=…%N`, at least 1).
    #[arg(long, value_parser = clap::value_parser!(u32).range(1..))]
    pub max_parallel: Option<u32>,
    /// One more `#SBATCH` line, e.g. `--sbatch-arg=--account=thermal` (repeatable).
    #[arg(long = "sbatch-arg")]
    pub sbatch_args: Vec<String>,
    /// Where the script and the per-task logs go (default: `slurm/` in the run store).
    #[arg(long)]
    pub dir: Option<PathBuf>,
    /// Only write the script; do not submit it.
    #[arg(long)]
    pub dry_run: bool,
    /// The sbatch program.
    #[arg(long, default_value = "sbatch")]
    pub sbatch: PathBuf,
}

/// `0-3,5,7-9` from sorted indices.
pub fn array_list(indices: &[usize]) -> String {
    let mut parts = Vec::new();
    let mut k = 0;
    while k < indices.len() {
        let start = indices[k];
        let mut end = start;
        while k + 1 < indices.len() && indices[k + 1] == end + 1 {
            k += 1;
            end = indices[k];
        }
        parts.push(if start == end {
            start.to_string()
        } else {
            format!("{start}-{end}")
        });
        k += 1;
    }
    parts.join(",")
}

/// `--time` as Slurm reads a time limit (`sbatch --time`): minutes, or `D-` days followed by
/// hours, with `:`-separated smaller units; refused here rather than by sbatch on the cluster,
/// after the script was written.
pub fn time_limit(v: &str) -> Result<String, String> {
    if ["UNLIMITED", "INFINITE", "-1"].contains(&v.to_ascii_uppercase().as_str()) {
        return Ok(v.to_owned());
    }
    let (days, rest) = match v.split_once('-') {
        Some((d, rest)) => (Some(d), rest),
        None => (None, v),
    };
    let fields: Vec<&str> = rest.split(':').collect();
    let numbers = days
        .into_iter()
        .chain(fields.iter().copied())
        .all(|f| !f.is_empty() && f.bytes().all(|b| b.is_ascii_digit()));
    // Without days: M, M:S or H:M:S; with days: D-H, D-H:M or D-H:M:S.
    if numbers && (1..=3).contains(&fields.len()) {
        return Ok(v.to_owned());
    }
    Err(format!(
        "{v:?} is not a Slurm time limit: give minutes (`90`), `M:S`, `H:M:S` (`02:30:00`), \
         `D-H`, `D-H:M` or `D-H:M:S` (`1-12:00:00`), or UNLIMITED (also 0 or -1)"
    ))
}

/// `HH:MM:SS` for a number of seconds, rounded up to whole minutes.
pub fn slurm_time(seconds: f64) -> String {
    let minutes = (seconds / 60.0).ceil().max(1.0) as u64;
    format!("{:02}:{:02}:00", minutes / 60, minutes % 60)
}

fn absolute(p: &Path) -> anyhow::Result<PathBuf> {
    std::path::absolute(p).with_context(|| format!("cannot make {} absolute", p.display()))
}

/// The sbatch script for `indices` of `sweep`.
pub fn script(
    sweep: &Sweep,
    spec: &Path,
    indices: &[usize],
    a: &SlurmArgs,
    logs: &Path,
) -> anyhow::Result<String> {
    let lab = std::env::current_exe().context("cannot find the astrea-lab binary")?;
    let longest_h = indices
        .iter()
        .map(|&i| sweep.runs[i].key.hours)
        .fold(0.0, f64::max);
    let time = a
        .time
        .clone()
        .unwrap_or_else(|| slurm_time((2.0 * longest_h * DEFAULT_S_PER_SIM_HOUR).max(600.0)));
    // sbatch reads an #SBATCH line up to its first blank: what goes there has none.
    let one_word = |what: &str, v: &str| {
        anyhow::ensure!(
            !v.is_empty() && !v.chars().any(char::is_whitespace),
            "{what} {v:?} goes on an #SBATCH line, which takes no blank and no empty value: {}",
            match what {
                "--sbatch-arg" => "give one option per --sbatch-arg",
                "the log directory" => "give --dir a directory whose path has no spaces",
                _ => "use one without spaces",
            }
        );
        Ok(())
    };
    one_word("the log directory", &logs.display().to_string())?;
    if let Some(p) = &a.partition {
        one_word("--partition", p)?;
    }
    for extra in &a.sbatch_args {
        one_word("--sbatch-arg", extra)?;
    }
    let quoted = |p: &Path| -> anyhow::Result<String> {
        let p = absolute(p)?.display().to_string();
        shlex::try_quote(&p)
            .map(|q| q.into_owned())
            .map_err(|e| anyhow::anyhow!("cannot quote {p:?} for the script: {e}"))
    };
    let mut s = String::from("#!/bin/bash\n");
    let _ = writeln!(s, "#SBATCH --job-name=astrea-{}", sweep.spec.name);
    let _ = writeln!(
        s,
        "#SBATCH --array={}{}",
        array_list(indices),
        a.max_parallel.map(|n| format!("%{n}")).unwrap_or_default()
    );
    let _ = writeln!(s, "#SBATCH --ntasks=1\n#SBATCH --cpus-per-task=1");
    let _ = writeln!(s, "#SBATCH --time={time}");
    let _ = writeln!(s, "#SBATCH --output={}/%A_%a.out", logs.display());
    if let Some(p) = &a.partition {
        let _ = writeln!(s, "#SBATCH --partition={p}");
    }
    for extra in &a.sbatch_args {
        let _ = writeln!(s, "#SBATCH {extra}");
    }
    let _ = writeln!(
        s,
        "# {} runs of sweep {}; each task runs one (astrea sweep plan lists them by number).\n\
         set -euo pipefail\n\
         exec {} sweep run-one {} --runs-dir {} --index \"$SLURM_ARRAY_TASK_ID\"",
        indices.len(),
        sweep.spec.name,
        quoted(&lab)?,
        quoted(spec)?,
        quoted(&sweep.runs_dir)?
    );
    Ok(s)
}

/// Runs `astrea sweep slurm`.
pub fn run(a: &SlurmArgs) -> anyhow::Result<ExitCode> {
    let sweep = ipc_types::exit::Classify::usage(Sweep::load(
        &a.common.spec,
        a.common.runs_dir.as_deref(),
    ))?;
    let todo: Vec<usize> = sweep
        .runs
        .iter()
        .enumerate()
        .filter(|(_, r)| Status::of(r) == Status::Todo)
        .map(|(i, _)| i)
        .collect();
    if todo.is_empty() {
        println!(
            "nothing to submit: every run of sweep {} is done or running ({} runs)",
            sweep.spec.name,
            sweep.runs.len()
        );
        return Ok(ExitCode::SUCCESS);
    }
    if let Some(&big) = todo.iter().find(|&&i| i >= MAX_ARRAY_INDEX) {
        bail!(
            "run {big} is beyond Slurm's default MaxArraySize ({MAX_ARRAY_INDEX}): split the \
             sweep into specs of at most {MAX_ARRAY_INDEX} runs"
        );
    }
    let dir = a
        .dir
        .clone()
        .unwrap_or_else(|| sweep.runs_dir.join("slurm"));
    let logs = absolute(&dir.join("logs"))?;
    // The script first: a refused one leaves no directory behind.
    let text = ipc_types::exit::Classify::usage(script(&sweep, &a.common.spec, &todo, a, &logs))?;
    crate::exec::create_out(&logs)?;
    let path = dir.join(format!("{}.sbatch", sweep.spec.name));
    std::fs::write(&path, &text).with_context(|| format!("cannot write {}", path.display()))?;
    println!(
        "wrote {} ({} array tasks, logs in {})",
        path.display(),
        todo.len(),
        logs.display()
    );
    if a.dry_run {
        println!(
            "--dry-run: not submitted; submit with `sbatch {}`",
            path.display()
        );
        return Ok(ExitCode::SUCCESS);
    }
    let out = Command::new(&a.sbatch)
        .arg("--parsable")
        .arg(&path)
        .output()
        .with_context(|| {
            format!(
                "cannot run {} (is Slurm installed and on PATH? --sbatch names the program)",
                a.sbatch.display()
            )
        })?;
    if !out.status.success() {
        bail!(
            "{} {} failed ({}): {}",
            a.sbatch.display(),
            path.display(),
            out.status,
            String::from_utf8_lossy(&out.stderr).trim()
        );
    }
    println!(
        "submitted job {}",
        String::from_utf8_lossy(&out.stdout).trim()
    );
    Ok(ExitCode::SUCCESS)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn array_lists_compress_runs_of_consecutive_indices() {
        assert_eq!(array_list(&[0, 1, 2, 3, 5, 7, 8, 9]), "0-3,5,7-9");
        assert_eq!(array_list(&[4]), "4");
        assert_eq!(array_list(&[]), "");
        assert_eq!(slurm_time(61.0), "00:02:00");
        assert_eq!(slurm_time(2.0 * 24.0 * 21.0 * 60.0), "16:48:00");
    }

    #[test]
    fn time_limits_are_taken_in_slurms_forms_only() {
        for ok in [
            "90",
            "0",
            "00:30",
            "INFINITE",
            "-1",
            "30:00",
            "02:30:00",
            "1-12",
            "1-12:30",
            "1-12:30:00",
            "unlimited",
        ] {
            assert_eq!(time_limit(ok).as_deref(), Ok(ok), "{ok}");
        }
        for bad in [
            "",
            "1h",
            "2:30:00:00",
            "1-",
            "-12",
            "1-2-3",
            "1:",
            ":30",
            "1.5",
            "1-12:30:00:00",
            "12 00",
        ] {
            let e = time_limit(bad).expect_err(bad);
            assert!(e.contains("not a Slurm time limit"), "{bad}: {e}");
        }
    }
}
