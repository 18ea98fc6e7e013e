//! Property tests of the record readers (`read_episodes`, `read_alpha`, `read_telemetry`,
//! `read_report`, `read_keyed_csv`, `is_completed`) on arbitrary file contents: random bytes,
//! files as the controller writes them after random edits, merged CSVs as the lab writes them,
//! deep JSON. Reading never panics, a refusal is a [`RecordError`] naming the file, and what is
//! read writes back and reads again the same. `make test` runs 256 cases per property with a
//! fixed seed, `make fuzz` the same properties with `PROPTEST_CASES` raised.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::fmt::Debug;
use std::path::{Path, PathBuf};

use prop_inputs::Reached;
use proptest::prelude::*;
use run_record::{
    ALPHA_CSV, AlphaRow, EPISODES_CSV, EpisodeEnd, EpisodeRow, FirstHours, RUN_JSON, RecordError,
    RunReport, TELEMETRY_CSV, TelemetryRow, is_completed, read_alpha, read_episodes,
    read_keyed_csv, read_report, read_telemetry,
};
use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// The columns the lab puts in front of a merged CSV's rows.
#[derive(Debug, PartialEq, Serialize, Deserialize)]
struct Key {
    arm: String,
    rep: u32,
    seed: u64,
}

/// The generators of record files.
mod files {
    use super::*;

    /// Pieces of CSV and JSON syntax and of these files' values, inserted by the mutations.
    pub const TOKENS: &[&str] = &[
        ",",
        "\"",
        "\"\"",
        "\n",
        "\r\n",
        "\r",
        " ",
        "\u{feff}",
        "\\",
        "{",
        "}",
        "[",
        "]",
        ":",
        "null",
        "true",
        "false",
        "NaN",
        "inf",
        "-inf",
        "1e400",
        "-0",
        "18446744073709551616",
        "-1",
        "0.5",
        "terminated",
        "run_ended",
        "applied",
        "\"completed\"",
        "\"steps\"",
        "\"first_4h\"",
        "episode",
        "alpha",
        "time_s",
        "window",
        "arm",
    ];

    /// Any f64: every bit pattern, the specials, ordinary values.
    pub fn number() -> impl Strategy<Value = f64> {
        prop_oneof![
            any::<u64>().prop_map(f64::from_bits),
            prop::sample::select(vec![f64::NAN, f64::INFINITY, f64::NEG_INFINITY, -0.0, 0.0]),
            -1e6..1e6f64,
        ]
    }

    pub fn episode() -> impl Strategy<Value = EpisodeRow> {
        (
            any::<u64>(),
            (number(), number(), any::<u64>()),
            prop::sample::select(vec![
                EpisodeEnd::Terminated,
                EpisodeEnd::Truncated,
                EpisodeEnd::RunEnded,
            ]),
            any::<bool>(),
            (number(), number(), number(), number(), number()),
        )
            .prop_map(
                |(episode, (start_time_s, end_time_s, steps), end, violated, nums)| EpisodeRow {
                    episode,
                    start_time_s,
                    end_time_s,
                    steps,
                    end,
                    violated,
                    peak_c: nums.0,
                    danger_pct: nums.1,
                    cpu_util_pct: nums.2,
                    alpha: nums.3,
                    reward: nums.4,
                },
            )
    }

    pub fn alpha() -> impl Strategy<Value = AlphaRow> {
        (
            any::<u64>(),
            (
                number(),
                prop::option::of(number()),
                prop::option::of(number()),
            ),
            (any::<String>(), "applied|rejected:[a-z_]{1,16}|[ -~]{0,8}"),
            (prop::option::of(number()), number()),
            (prop::option::of("[a-z-]{1,20}"), prop::option::of(number())),
        )
            .prop_map(
                |(
                    window,
                    (asked_at_s, applied_at_s, alpha),
                    (tool, status),
                    (latency_s, inf),
                    (lever, value),
                )| {
                    AlphaRow {
                        window,
                        asked_at_s,
                        applied_at_s,
                        tool,
                        alpha,
                        latency_s,
                        inference_s: inf,
                        status,
                        lever,
                        value,
                    }
                },
            )
    }

    pub fn telemetry() -> impl Strategy<Value = TelemetryRow> {
        (
            (number(), number(), number()),
            (prop::option::of(number()), prop::option::of(number())),
            (number(), number(), any::<usize>(), number()),
            (any::<u64>(), any::<u64>()),
        )
            .prop_map(
                |((time_s, peak_c, mean_c), (env_c, sun), n, (episodes, violations))| {
                    TelemetryRow {
                        time_s,
                        peak_c,
                        mean_c,
                        env_c,
                        sun,
                        cpu_util_pct: n.0,
                        alpha: n.1,
                        online_cores: n.2,
                        mean_freq_mhz: n.3,
                        episodes,
                        violations,
                    }
                },
            )
    }

    pub fn report() -> impl Strategy<Value = RunReport> {
        report_of(number)
    }

    /// A report as the loop writes it: every number finite (`serde_json` writes NaN and the
    /// infinities as `null`, which reads back as no number).
    pub fn written_report() -> impl Strategy<Value = Vec<u8>> {
        use prop::num::f64::{NEGATIVE, NORMAL, POSITIVE, SUBNORMAL, ZERO};
        report_of(|| POSITIVE | NEGATIVE | NORMAL | SUBNORMAL | ZERO)
            .prop_map(|r| serde_json::to_vec_pretty(&r).unwrap())
    }

    /// A report whose numbers come from `number`.
    fn report_of<S: Strategy<Value = f64>>(
        number: impl Fn() -> S,
    ) -> impl Strategy<Value = RunReport> {
        (
            (any::<u64>(), number(), any::<u64>(), any::<u64>()),
            (number(), number()),
            (any::<u64>(), number(), number()),
            (any::<u64>(), any::<u64>(), any::<u64>()),
            (number(), number(), any::<bool>()),
        )
            .prop_map(|(a, b, f, c, d)| RunReport {
                steps: a.0,
                mission_time_s: a.1,
                violations: a.2,
                episodes: a.3,
                episode_steps_mean: b.0,
                cpu_util_pct: b.1,
                cpu_util_range_pct: Some(b.1 / 2.0),
                first_4h: FirstHours {
                    violations: f.0,
                    episode_steps_mean: f.1,
                    cpu_util_pct: f.2,
                    cpu_util_range_pct: None,
                },
                alpha_accepted: c.0,
                alpha_rejected: c.1,
                deadline_overruns: c.2,
                final_alpha: d.0,
                wall_s: d.1,
                completed: d.2,
                period: None,
            })
    }

    /// `rows` as the controller writes them (header, then rows; nothing for no rows).
    pub fn csv<T: Serialize>(rows: &[T]) -> Vec<u8> {
        let mut w = csv::Writer::from_writer(Vec::new());
        for r in rows {
            w.serialize(r).unwrap();
        }
        w.into_inner().unwrap()
    }

    /// `rows` as the lab's merged CSV: key columns, then the row's.
    pub fn keyed_csv<T: Serialize>(rows: &[(Key, T)]) -> Vec<u8> {
        let mut w = csv::Writer::from_writer(Vec::new());
        for (i, (k, row)) in rows.iter().enumerate() {
            let one = csv(std::slice::from_ref(row));
            let mut r = csv::Reader::from_reader(&one[..]);
            if i == 0 {
                let mut h = vec!["arm", "rep", "seed"];
                h.extend(r.headers().unwrap().iter());
                w.write_record(&h).unwrap();
            }
            let rec = r.records().next().unwrap().unwrap();
            let (rep, seed) = (k.rep.to_string(), k.seed.to_string());
            let mut fields = vec![k.arm.as_str(), rep.as_str(), seed.as_str()];
            fields.extend(rec.iter());
            w.write_record(&fields).unwrap();
        }
        w.into_inner().unwrap()
    }

    pub fn key() -> impl Strategy<Value = Key> {
        ("[a-z_]{0,8}|.{0,4}", any::<u32>(), any::<u64>()).prop_map(|(arm, rep, seed)| Key {
            arm,
            rep,
            seed,
        })
    }

    /// A file of one to five `row`s, as the controller writes it.
    pub fn rows<T: Serialize>(row: impl Strategy<Value = T>) -> impl Strategy<Value = Vec<u8>> {
        prop::collection::vec(row, 1..6).prop_map(|r| csv(&r))
    }

    /// A merged CSV of one to five `row`s, as the lab writes it.
    pub fn keyed_rows<T: Serialize>(
        row: impl Strategy<Value = T>,
    ) -> impl Strategy<Value = Vec<u8>> {
        prop::collection::vec((key(), row), 1..6).prop_map(|r| keyed_csv(&r))
    }

    /// Valid contents of the four files, and of a merged CSV of each row type.
    pub fn valid() -> impl Strategy<Value = Vec<u8>> {
        let n = 0..6;
        prop_oneof![
            prop::collection::vec(episode(), n.clone()).prop_map(|r| csv(&r)),
            prop::collection::vec(alpha(), n.clone()).prop_map(|r| csv(&r)),
            prop::collection::vec(telemetry(), n.clone()).prop_map(|r| csv(&r)),
            report().prop_map(|r| serde_json::to_vec_pretty(&r).unwrap()),
            prop::collection::vec((key(), episode()), n.clone()).prop_map(|r| keyed_csv(&r)),
            prop::collection::vec((key(), alpha()), n.clone()).prop_map(|r| keyed_csv(&r)),
            prop::collection::vec((key(), telemetry()), n).prop_map(|r| keyed_csv(&r)),
        ]
    }

    /// Anything: random bytes, text, valid files after edits, valid files, deep JSON.
    pub fn contents() -> impl Strategy<Value = Vec<u8>> {
        prop_oneof![
            2 => prop::collection::vec(any::<u8>(), 0..512),
            2 => prop_inputs::any_text(TOKENS).prop_map(String::into_bytes),
            5 => prop_inputs::mutated_bytes(valid(), TOKENS),
            1 => valid(),
            1 => (1usize..5000, prop::sample::select(vec![("[", "]"), ("{\"a\":", "}")]))
                .prop_map(|(n, (open, close))| prop_inputs::deep(open, close, n).into_bytes()),
        ]
    }

    /// [`contents`], and in one case of four a file of the reader's own kind (`own`, with
    /// something to read), as written or after edits: of [`contents`] alone a reader reads
    /// rows from 3% of the cases at most (it refuses the rest or reads no rows from them).
    pub fn contents_for(
        own: impl Strategy<Value = Vec<u8>> + 'static,
    ) -> impl Strategy<Value = Vec<u8>> {
        let own = own.boxed();
        prop_oneof![
            6 => contents(),
            1 => own.clone(),
            1 => prop_inputs::mutated_bytes(own, TOKENS),
        ]
    }
}

/// A directory of this thread's, where each case writes its files: in memory where there is
/// a tmpfs at `/dev/shm` (millions of cases write five files each), else the temp directory.
fn dir() -> PathBuf {
    thread_local! {
        static DIR: tempfile::TempDir = {
            let shm = Path::new("/dev/shm");
            let mut b = tempfile::Builder::new();
            b.prefix("astrea-readers-props");
            if shm.is_dir() { b.tempdir_in(shm) } else { b.tempdir() }.unwrap()
        };
    }
    DIR.with(|d| d.path().to_path_buf())
}

/// The reader's answer is rows or an error naming `path`; rows write back and read the same.
/// Accepted is at least one row read: no rows (an empty file, a header alone) leave the round
/// trip nothing to check, and count with the refusals.
fn assert_typed<T>(read: Result<Vec<T>, RecordError>, path: &Path) -> Result<Reached, TestCaseError>
where
    T: Debug + Serialize + DeserializeOwned,
{
    match read {
        Err(e) => {
            prop_assert_eq!(e.path.as_path(), path);
            prop_assert!(!e.to_string().is_empty());
            Ok(Reached::Refused)
        }
        Ok(rows) => {
            let again = dir().join("again.csv");
            std::fs::write(&again, files::csv(&rows)).unwrap();
            let back: Vec<T> = run_record::read_csv(&again).unwrap();
            prop_assert_eq!(format!("{rows:?}"), format!("{back:?}"));
            Ok(read_any(&rows))
        }
    }
}

/// Accepted where `rows` holds a row, else (nothing read) with the refusals.
fn read_any<T>(rows: &[T]) -> Reached {
    if rows.is_empty() {
        Reached::Refused
    } else {
        Reached::Accepted
    }
}

/// The same for a merged CSV.
fn assert_keyed_typed<T>(path: &Path) -> Result<Reached, TestCaseError>
where
    T: Debug + Serialize + DeserializeOwned,
{
    match read_keyed_csv::<Key, T>(path) {
        Err(e) => {
            prop_assert_eq!(e.path.as_path(), path);
            Ok(Reached::Refused)
        }
        Ok(rows) => {
            let again = dir().join("again.csv");
            std::fs::write(&again, files::keyed_csv(&rows)).unwrap();
            let back = read_keyed_csv::<Key, T>(&again).unwrap();
            prop_assert_eq!(format!("{rows:?}"), format!("{back:?}"));
            Ok(read_any(&rows))
        }
    }
}

/// What `read_report` gives for the run directory `d`: a report that writes back and reads
/// the same, and agrees with `is_completed`, or an error naming the file.
fn assert_report_typed(d: &Path) -> Result<Reached, TestCaseError> {
    match read_report(d) {
        Err(e) => {
            prop_assert_eq!(e.path, d.join(RUN_JSON));
            Ok(Reached::Refused)
        }
        Ok(r) => {
            let text = serde_json::to_string(&r).unwrap();
            let back: RunReport = serde_json::from_str(&text).unwrap();
            prop_assert_eq!(format!("{r:?}"), format!("{back:?}"));
            prop_assert_eq!(is_completed(d), r.completed);
            Ok(Reached::Accepted)
        }
    }
}

/// The seed of this file's properties (unless `PROPTEST_RNG_SEED` is set).
const SEED: u64 = 0xA57_0007;

/// The share of cases that must reach each branch of each reader: about half of what
/// [`files::contents_for`] gives (12% to 16% of the cases read rows; of [`files::contents`]
/// alone, 0 to 3%).
const MIN_SHARE: f64 = 0.06;

/// Runs `check` on each of `contents` written to the file `name` of this thread's directory,
/// each branch reached by `min_share` of the cases at least.
fn reads_or_names(
    name: &str,
    contents: impl Strategy<Value = Vec<u8>>,
    min_share: f64,
    check: impl Fn(&Path) -> Result<Reached, TestCaseError>,
) {
    prop_inputs::run_reaching(SEED, &contents, min_share, |contents| {
        let path = dir().join(name);
        std::fs::write(&path, &contents).unwrap();
        check(&path)
    });
}

/// Whatever the run directory's files hold, each reader gives rows or a typed error; each
/// reader sees [`files::contents_for`] its own kind of file, and reads rows from
/// [`MIN_SHARE`] of the cases at least.
#[test]
fn every_reader_reads_any_file_or_names_it() {
    use files::{contents_for, rows};
    let d = dir();
    let episodes = contents_for(rows(files::episode()));
    reads_or_names(EPISODES_CSV, episodes, MIN_SHARE, |p| {
        assert_typed(read_episodes(&d), p)
    });
    let alpha = contents_for(rows(files::alpha()));
    reads_or_names(ALPHA_CSV, alpha, MIN_SHARE, |p| {
        assert_typed(read_alpha(&d), p)
    });
    let telemetry = contents_for(rows(files::telemetry()));
    reads_or_names(TELEMETRY_CSV, telemetry, MIN_SHARE, |p| {
        assert_typed(read_telemetry(&d), p)
    });
    let report = contents_for(files::written_report());
    reads_or_names(RUN_JSON, report, MIN_SHARE, |_| assert_report_typed(&d));
}

/// The same for a merged CSV, keyed by the lab's columns, of each row type.
#[test]
fn the_keyed_reader_reads_any_file_or_names_it() {
    use files::{contents_for, keyed_rows};
    let (merged, min) = ("merged.csv", MIN_SHARE);
    let episodes = contents_for(keyed_rows(files::episode()));
    reads_or_names(merged, episodes, min, assert_keyed_typed::<EpisodeRow>);
    let alpha = contents_for(keyed_rows(files::alpha()));
    reads_or_names(merged, alpha, min, assert_keyed_typed::<AlphaRow>);
    let telemetry = contents_for(keyed_rows(files::telemetry()));
    reads_or_names(merged, telemetry, min, assert_keyed_typed::<TelemetryRow>);
}

proptest! {
    #![proptest_config(prop_inputs::config(SEED))]

    /// What the controller writes reads back as written.
    #[test]
    fn written_rows_read_back(rows in prop::collection::vec(files::alpha(), 0..6)) {
        let path = dir().join(ALPHA_CSV);
        std::fs::write(&path, files::csv(&rows)).unwrap();
        let back = read_alpha(&dir()).unwrap();
        prop_assert_eq!(format!("{rows:?}"), format!("{back:?}"));
    }
}
