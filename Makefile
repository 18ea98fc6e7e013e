# ASTREA: two commands do everything on a fresh Debian 12 machine.
#   make demo   set up, build (release), run the main job
#   make test   set up, build (release), formatting and clippy, the aarch64 launcher, controller
#               and supervisor for the emulated tests, then the whole test suite
#   make check  the fast inner loop: formatting, clippy and unit tests of the changed crates
#   make fuzz   the property tests of the parsers of untrusted input at fuzzing scale (below)
#   make aarch64  every binary for the flight board (64-bit ARM, Cortex-A72) into target-aarch64/
#   make deb      the Debian packages astrea_<version>_{amd64,arm64}.deb into target/deb/
# Tests and the demo share the one release build in target/.

export PATH := $(HOME)/.cargo/bin:$(PATH)
CARGO ?= cargo

.PHONY: demo test check fuzz bootstrap build aarch64 bootstrap-aarch64 emulated-build deb lint bench bench-jitter budget clean-shm protocol protocol-v2 \
	protocol-v2-runs crossover-v2 learners-v1 headroom-v1 reports v2-compare

# The paper's ISS orbital-cycle experiment, 6 simulated hours, one repetition, SmolLM2
# supervisor, the paper's latencies, full speed (`astrea experiment --help` for the rest).
demo: build
	target/release/astrea demo --out results/demo

test: build lint emulated-build
	scripts/test-deps
	$(CARGO) test --release --workspace

# The fast inner loop (CONTRIBUTING.md): `cargo fmt --check`, then clippy and the unit tests
# of the crates the work tree changes (or the last commit, on a clean tree); no end-to-end
# suite. Needs one `make build` first (it reuses its release build).
check:
	scripts/check

build: bootstrap
	$(CARGO) build --release --workspace --bins

bootstrap:
	scripts/bootstrap

# The flight build (docs/flight.md): Debian 12's Rust 1.96 and aarch64 cross compilers, the
# aarch64 libtorch and a qemu prefix that looks like a Cortex-A72 (scripts/bootstrap-aarch64),
# then every binary for aarch64-unknown-linux-gnu into target-aarch64/ (scripts/build-aarch64).
# The x86-64 build in target/ is not touched.
aarch64: bootstrap bootstrap-aarch64
	scripts/build-aarch64

bootstrap-aarch64:
	scripts/bootstrap-aarch64

# The Debian packages (docs/flight.md, "Packages"), from the release build in target/ and, when
# `make aarch64` has built them, the binaries in target-aarch64/: target/deb/astrea_<version>_
# {amd64,arm64}.deb, each checked by lintian (scripts/deb; `make test` packs and installs amd64).
deb: build
	scripts/deb

# What the emulated end-to-end tests (tests/tests/emulated.rs) that `make test` runs need for
# aarch64, into target-aarch64/: the launcher, the controller and the supervisor (`make aarch64`
# builds every binary). The tests register, and remove, the binfmt_misc entry through which the
# aarch64 launcher execs its aarch64 children; they need root.
EMULATED_PACKAGES := -p launcher -p rl-controller -p llm-supervisor
emulated-build: bootstrap-aarch64
	ASTREA_AARCH64_PACKAGES="$(EMULATED_PACKAGES)" scripts/build-aarch64

# Property tests of every parser of untrusted input, at fuzzing scale. `make test` runs the
# same properties with proptest's 256 cases each and a fixed seed; this runs FUZZ_INPUTS
# generated inputs per target in total (split over the target's properties) with a new seed,
# printed: `PROPTEST_RNG_SEED=<seed> PROPTEST_CASES=<cases> cargo test --release -p <crate>
# --test <test>` replays a failure. `make fuzz FUZZ_TARGETS="validate checkpoint"` runs some.
#
# Inputs per second on the 2-core development machine (AMD EPYC Zen 5, AVX-512; 2026-12-25;
# both test threads at normal priority beside two `nice -n 19` controller runs), with the
# generators that reach each property's accepted branch (run_reaching), measured over 10^6
# inputs (validate, tool-call, checkpoint) or 10^5 (the rest), seed 20261225, and the time
# 10^7 inputs take at that rate:
#   target             crate / test                       props   inputs/s  10^7 inputs
#   validate           ipc-types / validate_props             4    172 000        58 s
#   tool-call          llm-supervisor / tool_call_props       2    134 000        75 s
#   grammar            llm-supervisor / grammar_props         2      3 500        48 min
#   launcher-config    launcher / config_props                4     16 100        10 min
#   controller-config  rl-controller / file_config_props      4     16 000        10 min
#   checkpoint         rl-controller / checkpoint_props       8    214 000        47 s
#   records            run-record / readers_props             8     13 900        12 min
#   All seven: about 1 h 25 min, plus the build; grammar (llama.cpp's sampler on every token)
#   dominates. `records` counts each reader's run as a property (4 + 3, and the written rows).
#   An earlier measurement, before those generators and under a heavier load (nice 15 beside
#   another test loop), was 1.25-2.8x slower for six targets and faster for checkpoint (286 000).
FUZZ_INPUTS ?= 10000000
FUZZ_SEED ?= $(shell date +%s)
FUZZ_TARGETS ?= validate tool-call grammar launcher-config controller-config checkpoint records
fuzz: bootstrap
	@set -e; for t in $(FUZZ_TARGETS); do \
	  case $$t in \
	    validate)          pkg=ipc-types;      test=validate_props;    n=4;; \
	    tool-call)         pkg=llm-supervisor; test=tool_call_props;   n=2;; \
	    grammar)           pkg=llm-supervisor; test=grammar_props;     n=2;; \
	    launcher-config)   pkg=launcher;       test=config_props;      n=4;; \
	    controller-config) pkg=rl-controller;  test=file_config_props; n=4;; \
	    checkpoint)        pkg=rl-controller;  test=checkpoint_props;  n=8;; \
	    records)           pkg=run-record;     test=readers_props;     n=8;; \
	    *) echo "unknown fuzz target $$t"; exit 2;; \
	  esac; \
	  cases=$$(( ($(FUZZ_INPUTS) + n - 1) / n )); \
	  echo "== fuzz $$t: $$n properties x $$cases cases, seed $(FUZZ_SEED)"; \
	  PROPTEST_CASES=$$cases PROPTEST_RNG_SEED=$(FUZZ_SEED) \
	    $(CARGO) test --release -p $$pkg --test $$test; \
	done

# The controller in real time beside SmolLM2 deciding every minute, both on core 0, for
# BENCH_MINUTES minutes (scripts/bench-jitter): the control period's deviation from its deadline.
# JITTER_FIFO=50 runs the controller under SCHED_FIFO, JITTER_LOAD=cpu keeps the other CPUs busy
# (stress-ng, installed if missing), e.g. `make bench-jitter JITTER_FIFO=50 JITTER_LOAD=cpu`.
BENCH_MINUTES ?= 11
export JITTER_FIFO JITTER_LOAD
bench-jitter: build
	scripts/bench-jitter $(BENCH_MINUTES)

# The payload's resource budget (scripts/budget, docs/flight.md): memory, flash per day, CPU
# time per period, update and decision on x86-64, instructions of the same under qemu (A72).
# Over an hour (the emulated SmolLM2 decisions); measurements are kept in target/budget/.
budget: build
	scripts/budget

# Formatting and lints, with warnings as errors (part of `make test`, so CI gates them; the
# release profile, sharing the build's dependencies).
lint:
	$(CARGO) fmt --all -- --check
	$(CARGO) clippy --release --workspace --all-targets -- -D warnings

# Remove the iceoryx2 resources of dead ASTREA processes.
clean-shm: build
	target/release/astrea clean

# The paper's protocol: 3 scenarios x 24 h x 3 repetitions, SmolLM2 and rules supervisors,
# into docs/results/ (hours of compute; interrupt and re-run to resume, finished runs are kept).
PROTOCOL_RUNS ?= docs/results/runs
protocol: build
	for s in iss-orbital iss-short ground; do \
	  for sup in llm rules; do \
	    target/release/astrea experiment --scenario $$s --supervisor $$sup --latency paper \
	      --speed max --out docs/results/$$s-$$sup --runs-dir $(PROTOCOL_RUNS) || exit $$?; \
	  done; \
	done

# The v2 protocol, as pre-registered (docs/preregistration.md): procedure v2 (the violation test
# `>`), 3 scenarios x 24 h x 5 seeds, the rules and random supervisors, SmolLM2 with freeze,
# then SmolLM2 with tune on ground and iss-orbital, in that order; then the content control
# (SmolLM2 against random, seed by seed). Days of one core: run it at low priority, e.g.
# `nice -n 19 make protocol-v2`; interrupt and re-run to resume. `ASTREA=path/to/astrea` runs
# another build's binaries (protocol-v2-runs does not build).
ASTREA ?= target/release/astrea
V2 := docs/results/v2
V2_RUNS := docs/results/runs-v2
V2_FLAGS := --repetitions 5 --seed 0 --latency paper --speed max --violation '>' \
	--runs-dir $(V2_RUNS) --jobs 2
protocol-v2: build protocol-v2-runs

protocol-v2-runs:
	for sup in rules random llm; do \
	  for s in ground iss-short iss-orbital; do \
	    $(ASTREA) experiment --scenario $$s --supervisor $$sup $(V2_FLAGS) \
	      --out $(V2)/$$s-$$sup || exit $$?; \
	  done; \
	done
	for s in ground iss-orbital; do \
	  $(ASTREA) experiment --scenario $$s --supervisor llm --alpha-semantics tune $(V2_FLAGS) \
	    --out $(V2)/$$s-llm-tune || exit $$?; \
	done
	$(MAKE) --no-print-directory v2-compare

# The v2 protocol's controls, from its experiments: SmolLM2 against random (H-content) and
# tune against freeze, seed by seed.
v2-compare:
	for s in ground iss-short iss-orbital; do \
	  $(ASTREA) compare $(V2)/$$s-llm $(V2)/$$s-random --out $(V2)/$$s-llm-vs-random || exit $$?; \
	done
	for s in ground iss-orbital; do \
	  $(ASTREA) compare $(V2)/$$s-llm-tune $(V2)/$$s-llm --out $(V2)/$$s-tune-vs-freeze || exit $$?; \
	done

# The window x latency crossover map on the ISS (docs/preregistration-crossover.md): 65 runs
# of 12 h, resumable; then its report.
crossover-v2: build
	$(ASTREA) sweep run docs/sweeps/crossover-v2.toml --jobs 2
	$(ASTREA) sweep report docs/sweeps/crossover-v2.toml

# The learners against PID and the oracles, as pre-registered (docs/preregistration-learners.md):
# sac, residual-pid and sac-lagrangian x ground and ISS x seeds 0-9 x 24 h, procedure v2, in
# procedure v2's run store (plain SAC's seeds 0-4 are the v2 protocol's baseline runs, reused by
# their keys); PID, bang-bang and the oracles in-process. Hours of two cores: run it at low
# priority, e.g. `nice -n 19 make learners-v1`; interrupt and re-run to resume. No build, like
# protocol-v2-runs (`ASTREA=path/to/astrea`).
LEARNERS_V1 := docs/results/learners-v1
LEARNERS_V1_FLAGS := --plants ground,iss --seeds 0,1,2,3,4,5,6,7,8,9 --hours 24 \
	--learners sac,residual-pid,sac-lagrangian --violation '>'
learners-v1:
	$(ASTREA) learners $(LEARNERS_V1_FLAGS) --jobs 2 --out $(LEARNERS_V1) --runs-dir $(V2_RUNS)

# The levers' headroom map, as pre-registered (docs/preregistration-headroom.md): each
# registered setting of docs/headroom/map-v1.toml against the default run of the same plant,
# learner and seed, 24 h, seeds 0-9, in procedure v2's run store (the default runs are
# learners-v1's). Hours of two cores: `nice -n 19 make headroom-v1`, resumable; no build, like
# learners-v1 (`ASTREA=path/to/astrea`).
headroom-v1:
	$(ASTREA) headroom docs/headroom/map-v1.toml --jobs 2

# Every committed report rendered again from its committed CSVs and run store, with no run
# made: the experiments (report.md), the comparisons, the dose-response, the crossover map, the
# protocol's violation tests under one Holm correction (docs/results/v2-family: all of them;
# docs/results/v2-family-24h: the 24 h tests alone), and the learners' comparison once its
# runs.csv is committed.
V2_SETS := ground-rules ground-random ground-llm ground-llm-tune iss-short-rules \
	iss-short-random iss-short-llm iss-orbital-rules iss-orbital-random iss-orbital-llm \
	iss-orbital-llm-tune
reports: build
	for d in docs/results/*/results.json $(V2)/*/results.json; do \
	  $(ASTREA) report $$(dirname $$d) >/dev/null || exit $$?; \
	done
	$(MAKE) --no-print-directory v2-compare
	$(ASTREA) dose-response --plants ground,iss --seeds 0,1,2 --hours 12 --violation '>' \
	  --out docs/results/dose-response-v2 --report-only >/dev/null
	$(ASTREA) sweep report docs/sweeps/crossover-v2.toml
	$(ASTREA) family $(addprefix $(V2)/,$(V2_SETS)) --out docs/results/v2-family >/dev/null
	$(ASTREA) family $(addprefix $(V2)/,$(V2_SETS)) --duration '24 h' \
	  --out docs/results/v2-family-24h >/dev/null
	if [ -f docs/results/headroom-v1/headroom.csv ]; then \
	  $(ASTREA) headroom docs/headroom/map-v1.toml --report-only >/dev/null || exit $$?; \
	fi
	if [ -f $(LEARNERS_V1)/runs.csv ]; then \
	  $(ASTREA) learners $(LEARNERS_V1_FLAGS) --out $(LEARNERS_V1) --runs-dir $(V2_RUNS) \
	    --report-only >/dev/null || exit $$?; \
	fi
