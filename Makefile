# ASTREA: two commands do everything on a fresh Debian 12 machine.
#   make demo   set up, build (release), run the main job
#   make test   set up, build (release), run the whole test suite
# Tests and the demo share the one release build in target/.

export PATH := $(HOME)/.cargo/bin:$(PATH)
CARGO ?= cargo

.PHONY: demo test bootstrap build lint bench clean-shm

demo: build
	target/release/astrea demo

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
