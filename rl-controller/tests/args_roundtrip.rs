//! The controller's command line as a typed contract: for every generated [`ControllerArgs`],
//! the controller's own parser (`rl_controller::cli::Cli`, the clap parser `rl-controller` runs)
//! reads back from [`ControllerArgs::to_argv`] exactly the settings it was built from. Numbers
//! are finite and ≥ 0 (the controller refuses the rest when it checks them), paths UTF-8 (a
//! path starting with `-` is why `to_argv` writes `--flag=value`: this property found it).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::path::PathBuf;

use child_args::values::Choice;
use child_args::{
    AlphaSemantics, ControllerArgs, Kernels, LatencyModel, Learner, Mode, PlantKind, Scenario,
    Speed,
};
use clap::Parser;
use proptest::prelude::*;
use rl_controller::cli::Cli;

fn number() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(1.0),
        0.0f64..1e9,
        (0u32..1_000_000).prop_map(|x| f64::from(x) / 7.0),
        Just(f64::MIN_POSITIVE),
        Just(1e300),
    ]
}

fn positive() -> impl Strategy<Value = f64> {
    number().prop_filter("> 0", |x| *x > 0.0)
}

fn path() -> impl Strategy<Value = Option<PathBuf>> {
    prop::option::of("[a-zA-Z0-9_./ é-]{1,24}".prop_map(PathBuf::from))
}

fn args() -> impl Strategy<Value = ControllerArgs> {
    let latency = prop_oneof![
        Just(LatencyModel::Real),
        Just(LatencyModel::Paper),
        number().prop_map(LatencyModel::Fixed),
        number().prop_map(LatencyModel::Scale),
        number().prop_map(LatencyModel::PaperTimes),
    ];
    let speed = prop_oneof![Just(Speed::Max), positive().prop_map(Speed::Factor)];
    let semantics = prop::option::of(prop_oneof![
        Just(AlphaSemantics::Freeze),
        Just(AlphaSemantics::Tune),
        positive().prop_map(AlphaSemantics::Fixed),
    ]);
    (
        (
            prop::sample::select(vec![PlantKind::Sim, PlantKind::Sysfs]),
            prop::sample::select(vec![Scenario::Iss, Scenario::Ground]),
            prop::sample::select(vec![Mode::Auto, Mode::Supervised]),
            speed,
            prop::option::of(number()),
            any::<u64>(),
            path(),
        ),
        (
            latency,
            prop::option::of(number()),
            path(),
            path(),
            semantics,
            positive(),
            prop::sample::select(vec![Kernels::Portable, Kernels::Native]),
        ),
        prop::option::of(prop::sample::select(Learner::ALL.to_vec())),
    )
        .prop_map(
            |(
                (plant, scenario, mode, speed, hours, seed, checkpoint_dir),
                (latency, window_min, config, record, alpha_semantics, record_every_s, kernels),
                learner,
            )| ControllerArgs {
                plant,
                scenario,
                mode,
                speed,
                hours,
                seed,
                checkpoint_dir,
                latency,
                window_min,
                config,
                record,
                alpha_semantics,
                record_every_s,
                kernels,
                learner,
            },
        )
}

proptest! {
    #![proptest_config(prop_inputs::config(0xA57_0030))]

    #[test]
    fn the_controller_parses_back_what_to_argv_writes(x in args()) {
        let argv = x.to_argv();
        let cli = Cli::try_parse_from(std::iter::once("rl-controller".to_owned()).chain(argv.clone()))
            .map_err(|e| TestCaseError::fail(format!("{argv:?}: {e}")))?;
        prop_assert_eq!(cli.run, x, "{:?}", argv);
    }
}

#[test]
fn no_arguments_are_the_default_settings() {
    let cli = Cli::try_parse_from(["rl-controller"]).unwrap();
    assert_eq!(cli.run, ControllerArgs::default());
    let again = Cli::try_parse_from(
        std::iter::once("rl-controller".to_owned()).chain(ControllerArgs::default().to_argv()),
    )
    .unwrap();
    assert_eq!(again.run, ControllerArgs::default());
}
