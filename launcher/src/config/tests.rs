//! Tests of the config: defaults, parsing, the messages of a refused key or value, the checks
//! against the machine, and the shipped files.

#![allow(clippy::unwrap_used, clippy::expect_used)]

use ipc_types::latency::LatencyModel;

use super::values::{LATENCIES, SPEEDS};
use super::*;

fn parse(text: &str) -> Result<Config, ConfigError> {
    Config::parse(text, Path::new("test.toml"))
}

fn bins() -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    for b in ["rl-controller", "llm-supervisor"] {
        std::fs::write(dir.path().join(b), "").unwrap();
    }
    dir
}

fn shipped(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("config")
        .join(name)
}

#[test]
fn an_empty_file_is_all_defaults() {
    let c = parse("").unwrap();
    assert_eq!(c, Config::default());
    assert_eq!(c.prefix, "astrea");
    assert_eq!(c.controller.cpus, vec![0]);
    assert!(
        c.controller.nice < c.supervisor.nice,
        "controller wins core 0"
    );
    assert_eq!(c.controller.mode, Mode::Supervised);
    assert_eq!(c.controller.speed, Speed::REAL_TIME);
    assert_eq!(c.supervisor.backend, Backend::Llama);
    assert_eq!(c.restart, RestartConfig::default());
    assert_eq!(c.failsafe.managed_cpus.len(), 15);
}

#[test]
fn a_table_left_half_empty_takes_the_rest_from_its_default() {
    let c = parse("[controller]\nseed = 7\n[restart]\nintensity = 9\n").unwrap();
    assert_eq!(
        c.controller,
        ControllerConfig {
            seed: 7,
            ..ControllerConfig::default()
        }
    );
    assert_eq!(
        c.restart,
        RestartConfig {
            intensity: 9,
            ..RestartConfig::default()
        }
    );
}

#[test]
fn an_unknown_key_is_an_error_naming_it() {
    let err = parse("[controller]\nnicenes = 3\n").unwrap_err();
    assert!(
        err.to_string()
            .starts_with("test.toml: controller.nicenes: unknown field `nicenes`"),
        "{err}"
    );
    assert!(err.to_string().contains("(line 2, column 1)"), "{err}");
    let err = parse("restrat = 1\n").unwrap_err();
    assert!(err.to_string().contains("restrat"), "{err}");
}

#[test]
fn a_misspelt_mode_is_refused_naming_the_file_the_key_and_the_allowed_values() {
    let err = parse("[controller]\nmode = \"supervized\"\n").unwrap_err();
    assert_eq!(
        err.to_string(),
        "test.toml: controller.mode = \"supervized\" is not one of: auto, supervised \
         (line 2, column 8)"
    );
}

/// Every typed setting refuses a value its child would refuse, with the key, the value and
/// what is allowed.
#[test]
fn each_typed_setting_refuses_an_unknown_value_with_the_key_and_the_allowed_values() {
    let cases = [
        (
            "[controller]\nplant = \"simulator\"",
            "controller.plant = \"simulator\"",
            "sim, sysfs",
        ),
        (
            "[controller]\nscenario = \"mars\"",
            "controller.scenario = \"mars\"",
            "iss, ground",
        ),
        (
            "[controller]\nmode = \"Auto\"",
            "controller.mode = \"Auto\"",
            "auto, supervised",
        ),
        (
            "[controller]\nspeed = \"fast\"",
            "controller.speed = \"fast\"",
            SPEEDS,
        ),
        (
            "[controller]\nspeed = \"0\"",
            "controller.speed = \"0\"",
            SPEEDS,
        ),
        (
            "[controller]\nspeed = \"-2\"",
            "controller.speed = \"-2\"",
            SPEEDS,
        ),
        (
            "[controller]\nspeed = \"inf\"",
            "controller.speed = \"inf\"",
            SPEEDS,
        ),
        (
            "[controller]\nspeed = \"NaN\"",
            "controller.speed = \"NaN\"",
            SPEEDS,
        ),
        ("[controller]\nspeed = 0", "controller.speed = 0", SPEEDS),
        (
            "[controller]\nspeed = -1.5",
            "controller.speed = -1.5",
            SPEEDS,
        ),
        (
            "[controller]\nlatency = \"slow\"",
            "controller.latency = \"slow\"",
            LATENCIES,
        ),
        (
            "[controller]\nlatency = \"fixed:-1\"",
            "controller.latency = \"fixed:-1\"",
            LATENCIES,
        ),
        (
            "[supervisor]\nbackend = \"gpt\"",
            "supervisor.backend = \"gpt\"",
            "llama, rules, mock, random, openai",
        ),
    ];
    for (text, key_value, allowed) in cases {
        let err = parse(text).unwrap_err();
        let want = format!("test.toml: {key_value} is not one of: {allowed} (line 2, column ");
        assert!(err.to_string().starts_with(&want), "{text:?}: {err}");
        assert!(
            matches!(err, ConfigError::BadValue { .. }),
            "{text:?}: {err:?}"
        );
    }
}

#[test]
fn a_value_of_the_wrong_type_names_the_key_and_the_allowed_values() {
    let err = parse("[controller]\nmode = 3\n").unwrap_err();
    let msg = err.to_string();
    assert!(
        msg.starts_with("test.toml: controller.mode = 3 is not valid: invalid type: integer"),
        "{msg}"
    );
    assert!(msg.contains("auto, supervised"), "{msg}");
    let err = parse("[supervisor]\nwindow_min = \"90\"\n").unwrap_err();
    assert!(
        err.to_string()
            .starts_with("test.toml: supervisor.window_min = \"90\" is not valid"),
        "{err}"
    );
}

#[test]
fn keys_are_named_however_the_file_spells_the_table() {
    for text in [
        "controller.mode = \"manual\"\n",
        "controller = { mode = \"manual\" }\n",
        "# a comment\n\n[controller]\nseed = 1\nmode = \"manual\"\n",
    ] {
        let err = parse(text).unwrap_err();
        assert!(
            err.to_string()
                .contains("controller.mode = \"manual\" is not one of: auto, supervised"),
            "{text:?}: {err}"
        );
    }
    let err = parse("[controller]\ncpus = [0, \"one\"]\n").unwrap_err();
    assert!(
        err.to_string().contains("controller.cpus[1] = \"one\""),
        "{err}"
    );
}

#[test]
fn a_syntax_error_keeps_tomls_message() {
    let err = parse("[controller\nmode = \"auto\"\n").unwrap_err();
    assert!(matches!(err, ConfigError::Parse { .. }), "{err:?}");
    assert!(err.to_string().contains("line 1"), "{err}");
}

#[test]
fn every_accepted_spelling_reaches_the_child_as_the_value_it_means() {
    let c = parse(
        "[controller]\nmode = \"auto\"\nscenario = \"ground\"\nspeed = \"1.0\"\n\
         latency = \"fixed:45.0\"\n",
    )
    .unwrap();
    assert_eq!(c.controller.speed.factor(), Some(1.0));
    assert_eq!(c.controller.latency, Some(LatencyModel::Fixed(45.0)));
    // The child gets the typed values, each spelled as it prints (the shortest form that
    // reads back the same value).
    let a = c.controller.args();
    for flag in ["--scenario=ground", "--latency=fixed:45"] {
        assert!(a.iter().any(|x| x == flag), "{flag} not in {a:?}");
    }
    // Auto mode and real time are the controller's own defaults: not written.
    assert!(
        !a.iter()
            .any(|x| x.starts_with("--mode") || x.starts_with("--speed")),
        "{a:?}"
    );
    let c = parse("[controller]\nspeed = \"max\"\n").unwrap();
    assert_eq!(c.controller.speed, Speed::Max);
    assert!(c.controller.args().iter().any(|x| x == "--speed=max"));
    // A TOML number is taken too.
    let c = parse("[controller]\nspeed = 20\n").unwrap();
    assert!(c.controller.args().iter().any(|x| x == "--speed=20"));
    for backend in ["llama", "rules", "random"] {
        let c = parse(&format!("[supervisor]\nbackend = \"{backend}\"\n")).unwrap();
        assert_eq!(c.supervisor.args()[0], format!("--backend={backend}"));
    }
}

/// The defaults give the settings the launcher has always passed; what equals the child's own
/// default is not written.
#[test]
fn the_default_command_lines_carry_only_what_differs_from_the_childs_defaults() {
    let c = Config::default();
    assert_eq!(
        c.controller.args(),
        [
            "--mode=supervised",
            "--checkpoint-dir=target/astrea-run/checkpoint",
        ]
    );
    let model = ipc_types::paths::default_model().display().to_string();
    assert_eq!(
        c.supervisor.args(),
        [
            "--backend=llama".to_owned(),
            "--window-min=15".to_owned(),
            format!("--model={model}"),
        ]
    );
}

#[test]
fn a_cpu_that_does_not_exist_is_refused() {
    let b = bins();
    let c = parse("[controller]\ncpus = [7]\n[supervisor]\nbackend = \"mock\"\n").unwrap();
    let err = c.validate(&[0, 1], b.path()).unwrap_err();
    assert!(
        matches!(
            err,
            ConfigError::NoSuchCpu {
                field: "controller.cpus",
                cpu: 7,
                ..
            }
        ),
        "{err}"
    );
}

/// Regression: `astrea run --check` said ok to a `log_dir` that cannot be created (an
/// existing file, or a path under one), and `astrea run` then exited 3.
#[test]
fn a_log_dir_that_cannot_be_created_is_unavailable_and_nothing_is_created() {
    let b = bins();
    let tmp = tempfile::tempdir().unwrap();
    let file = tmp.path().join("logs");
    std::fs::write(&file, "").unwrap();
    for (log_dir, at) in [(file.clone(), &file), (file.join("run/a"), &file)] {
        let mut c = parse("[supervisor]\nbackend = \"mock\"\n").unwrap();
        c.log_dir.clone_from(&log_dir);
        let err = c.validate(&[0], b.path()).unwrap_err();
        assert_eq!(err.exit_code(), ipc_types::exit::UNAVAILABLE, "{err}");
        assert_eq!(
            err.to_string(),
            format!(
                "log_dir {}: {} is not a directory; point log_dir at a directory the launcher \
                 may create",
                log_dir.display(),
                at.display()
            )
        );
    }
    // A directory that does not exist yet, under one that does, is fine, and is not made.
    let mut c = parse("[supervisor]\nbackend = \"mock\"\n").unwrap();
    c.log_dir = tmp.path().join("new/logs");
    c.validate(&[0], b.path()).unwrap();
    assert!(!tmp.path().join("new").exists());
}

#[test]
fn a_mock_supervisor_needs_no_model_and_a_bad_nice_is_refused() {
    let b = bins();
    let c = parse("[supervisor]\nbackend = \"mock\"\nmodel = \"/nonexistent\"\n").unwrap();
    c.validate(&[0], b.path()).unwrap();
    let c = parse("[supervisor]\nbackend = \"mock\"\nnice = 40\n").unwrap();
    let err = c.validate(&[0], b.path()).unwrap_err();
    assert!(err.to_string().starts_with("supervisor.nice: "), "{err}");
}

#[test]
fn a_zero_timeout_is_refused_under_its_own_key() {
    let b = bins();
    for (table, text) in [
        (
            "controller",
            "[supervisor]\nbackend = \"mock\"\n[controller]\n",
        ),
        ("supervisor", "[supervisor]\nbackend = \"mock\"\n"),
    ] {
        for key in ["heartbeat_timeout_s", "startup_timeout_s"] {
            let c = parse(&format!("{text}{key} = 0.0\n")).unwrap();
            let err = c.validate(&[0], b.path()).unwrap_err();
            assert_eq!(
                err.to_string(),
                format!("{table}.{key}: must be a number of seconds > 0"),
            );
        }
    }
}

#[test]
fn the_shipped_configs_parse() {
    for f in ["sim.toml", "payload.toml"] {
        Config::load(&shipped(f)).unwrap_or_else(|e| panic!("{f}: {e}"));
    }
    let sim = Config::load(&shipped("sim.toml")).unwrap();
    assert_eq!(sim.controller.plant, PlantKind::Sim);
    let payload = Config::load(&shipped("payload.toml")).unwrap();
    assert_eq!(payload.controller.plant, PlantKind::Sysfs);
    assert_eq!(payload.controller.mode, Mode::Supervised);
    assert_eq!(payload.supervisor.backend, Backend::Llama);
    // One window per ISS orbit.
    assert_eq!(payload.supervisor.window_min, 90.0);
    // The prompt cache in the package's state directory, passed to the llama supervisor only.
    let cache = "/var/lib/astrea/prompt-cache";
    assert_eq!(
        payload.supervisor.prompt_cache.as_deref(),
        Some(Path::new(cache))
    );
    assert!(
        payload
            .supervisor
            .args()
            .contains(&format!("--prompt-cache={cache}"))
    );
    let mut mock = payload.supervisor.clone();
    mock.backend = Backend::Mock;
    assert!(!mock.args().iter().any(|a| a.starts_with("--prompt-cache")));
    // The Debian package's simulation config (launcher/deb/sim.toml, /etc/astrea/sim.toml).
    let deb = Path::new(env!("CARGO_MANIFEST_DIR")).join("deb/sim.toml");
    let deb = Config::load(&deb).unwrap_or_else(|e| panic!("deb/sim.toml: {e}"));
    assert_eq!(deb.controller.plant, PlantKind::Sim);
    assert_eq!(deb.bin_dir.as_deref(), Some(Path::new("/usr/bin")));
}

/// sim.toml says every value it shows is the default: it is the documentation of
/// the defaults, so it must agree with the `Default` impls.
#[test]
fn sim_toml_shows_the_defaults() {
    let sim = Config::load(&shipped("sim.toml")).unwrap();
    assert_eq!(sim, Config::default());
}

#[test]
fn args_carry_the_settings() {
    let c = parse("[controller]\nspeed = \"20\"\nextra_args = [\"--hours\", \"1\"]\n").unwrap();
    let a = c.controller.args();
    assert!(a.iter().any(|x| x == "--speed=20"));
    assert!(a.ends_with(&["--hours".to_owned(), "1".to_owned()]));
    let s = c.supervisor.args();
    assert!(s.iter().any(|x| x.starts_with("--model=")));
}

#[test]
fn an_empty_cpu_list_is_refused_and_any_means_not_pinned() {
    let err = parse("[controller]\ncpus = []\n").unwrap_err();
    assert_eq!(err.exit_code(), ipc_types::exit::USAGE);
    assert!(
        err.to_string().contains(
            "controller.cpus = [] is not one of: a non-empty list of CPUs such as [0], \"any\" (not pinned)"
        ),
        "{err}"
    );
    assert!(parse("[supervisor]\ncpus = \"all\"\n").is_err());
    let c = parse("[controller]\ncpus = \"any\"\n[supervisor]\ncpus = [1, 0]\n").unwrap();
    assert!(c.controller.cpus.is_empty());
    assert_eq!(c.supervisor.cpus, vec![1, 0]);
}

#[test]
fn extra_args_that_repeat_a_written_flag_are_refused_with_the_table() {
    let b = bins();
    // A key left at the child's default is not written, so extra_args may still give it (the
    // shipped payload config passes the supervisor `--threads 1` this way).
    let ok = parse("[supervisor]\nextra_args = [\"--threads\", \"1\"]\n").unwrap();
    assert!(ok.validate(&[0, 1], b.path()).is_ok());
    let c =
        parse("[controller]\nscenario = \"ground\"\nextra_args = [\"--scenario=iss\"]\n").unwrap();
    let err = c.validate(&[0, 1], b.path()).unwrap_err();
    assert_eq!(err.exit_code(), ipc_types::exit::USAGE);
    let msg = err.to_string();
    assert!(
        msg.contains("controller.extra_args") && msg.contains("repeats --scenario"),
        "{msg}"
    );
    let c =
        parse("[supervisor]\nwindow_min = 90.0\nextra_args = [\"--window-min\", \"5\"]\n").unwrap();
    let msg = c.validate(&[0, 1], b.path()).unwrap_err().to_string();
    assert!(
        msg.contains("supervisor.extra_args") && msg.contains("--window-min"),
        "{msg}"
    );
}
