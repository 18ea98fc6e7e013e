# ASTREA: two commands do everything on a fresh Debian 12 machine.
#   make demo   set up, build (release), run the main job
#   make test   set up, build (release), run the whole test suite
# Tests and the demo share the one release build in target/.

export PATH := $(HOME)/.cargo/bin:$(PATH)
CARGO ?= cargo

.PHONY: demo test bootstrap build lint bench clean-shm protocol

# The paper's ISS orbital-cycle experiment, 6 simulated hours, one repetition, SmolLM2
# supervisor, the paper's latencies, full speed (`astrea experiment --help` for the rest).
demo: build
	target/release/astrea demo --out results/demo

test: build
	$(CARGO) test --release --workspace

build: bootstrap
	$(CARGO) build --release --workspace --bins

bootstrap:
	scripts/bootstrap

# Formatting and lints (not part of `make test`: clippy builds in another profile).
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
