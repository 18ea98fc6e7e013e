//! The supervisor's command line as a typed contract: for every generated [`SupervisorArgs`],
//! the supervisor's own parser (`llm_supervisor::cli::Cli`) reads back from
//! [`SupervisorArgs::to_argv`] exactly the settings it was built from (numbers finite and
//! ≥ 0, paths UTF-8).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use child_args::{Backend, SupervisorArgs};
use clap::Parser;
use llm_supervisor::cli::Cli;
use proptest::prelude::*;

fn number() -> impl Strategy<Value = f64> {
    prop_oneof![Just(0.0), Just(15.0), 0.0f64..1e9, Just(1e300)]
}

fn args() -> impl Strategy<Value = SupervisorArgs> {
    (
        prop::sample::select(vec![
            Backend::Llama,
            Backend::Rules,
            Backend::Mock,
            Backend::Random,
            Backend::Openai,
        ]),
        prop::sample::select(<child_args::Lever as child_args::values::Choice>::ALL.to_vec()),
        number(),
        prop::option::of(number()),
        prop::option::of(number()),
        prop::option::of("[a-zA-Z0-9_./ é-]{1,24}".prop_map(PathBuf::from)),
        (
            prop::option::of("http://[a-z0-9.:/-]{1,24}"),
            prop_oneof![Just(120.0), 0.001f64..1e6],
        ),
        prop::option::of("[a-zA-Z0-9_./ é-]{1,24}".prop_map(PathBuf::from)),
        1i32..=i32::MAX,
        any::<u32>(),
    )
        .prop_map(
            |(
                backend,
                lever,
                window_min,
                window_s,
                recover_within_s,
                model,
                (url, timeout_s),
                prompt_cache,
                threads,
                seed,
            )| {
                SupervisorArgs {
                    backend,
                    lever,
                    // With --window-s the minutes are not written, so they read back as the
                    // default.
                    window_min: if window_s.is_some() { 60.0 } else { window_min },
                    window_s,
                    recover_within_s,
                    model,
                    url,
                    timeout_s,
                    prompt_cache,
                    threads,
                    seed,
                }
            },
        )
}

proptest! {
    #![proptest_config(prop_inputs::config(0xA57_0031))]

    #[test]
    fn the_supervisor_parses_back_what_to_argv_writes(x in args()) {
        let argv = x.to_argv();
        let cli = Cli::try_parse_from(std::iter::once("llm-supervisor".to_owned()).chain(argv.clone()))
            .map_err(|e| TestCaseError::fail(format!("{argv:?}: {e}")))?;
        prop_assert_eq!(cli.run, x, "{:?}", argv);
    }
}

#[test]
fn no_arguments_are_the_default_settings() {
    let cli = Cli::try_parse_from(["llm-supervisor"]).unwrap();
    assert_eq!(cli.run, SupervisorArgs::default());
}
