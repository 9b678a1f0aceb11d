# DERL: the two commands a new user needs are `make demo` and `make test`.
# Both set up everything themselves (libtorch in a project-local venv on first use).

SHELL := /bin/bash
.SHELLFLAGS := -eu -o pipefail -c
VENV ?= $(CURDIR)/.venv
# tch/torch-sys find libtorch through this python (scripts/setup-libtorch.sh).
TORCH_ENV = LIBTORCH_USE_PYTORCH=1 VIRTUAL_ENV=$(VENV) PATH="$(VENV)/bin:$$PATH"
FUZZ_SECONDS ?= 15
FUZZ_UNIT_TIMEOUT ?= 2
# `cargo fuzz` needs nightly features: a nightly toolchain if present, else bootstrap.
FUZZ = $(shell rustup toolchain list 2>/dev/null | grep -q nightly && echo "cargo +nightly fuzz" || echo "RUSTC_BOOTSTRAP=1 cargo fuzz")
FUZZ_TARGETS = parse jit_diff automaton
# Each long step prints its wall and CPU time ("[test-rust] 612.3 s wall, ...")
# so a CI log shows where `make test` spends its time.
TIMED = TIMEFORMAT='[$(1)] %R s wall, %U s user, %S s sys'; time
TIME = $(call TIMED,$@)

.PHONY: all build derlc derl-bin test test-build test-rust test-python test-python-run python python-deps python-lint bench-python test-long demo results bench baselines fuzz fuzz-smoke soundness lint fmt libtorch cargo-fuzz clean

all: build

## libtorch: create .venv with torch==2.13.0 when it is missing (idempotent)
libtorch:
	@scripts/setup-libtorch.sh > /dev/null

## build: everything, release
build: libtorch
	$(TORCH_ENV) cargo build --release --workspace

## derlc: the compiler alone (needs no libtorch). `--workspace` resolves the
## dependencies' features as the test build does (python/Cargo.toml lists the
## ones dev-dependencies add), so after `make test-rust` nothing is recompiled.
derlc:
	cargo build --release --workspace --bin derlc

## test: the whole suite: unit, integration, property, snapshot tests, the Python
## package's tests and a short fuzz run. Every cargo build of the workspace
## first (test-build); then the Rust tests beside the fuzz smoke (both only
## compute; each one's output is printed whole when it ends); the Python tests
## last and alone, since the Ray head node they start misses its own timeouts
## ("waiting for GCS") on a machine loaded by other steps. `make test-rust`,
## `test-python`, `fuzz-smoke` run one alone.
test: test-build
	$(MAKE) --no-print-directory -j2 --output-sync=target test-rust fuzz-smoke
	$(MAKE) --no-print-directory test-python-run

## test-build: the test binaries, derlc, derl and the Python package, each
## crate compiled once (see derlc); cargo is not run again while tests run
test-build: libtorch python-deps
	$(TIME) $(TORCH_ENV) cargo test --workspace --release --no-run
	$(MAKE) --no-print-directory python derlc derl-bin

test-rust: libtorch
	$(TIME) $(TORCH_ENV) cargo test --workspace --release

## python-deps: the pinned packages of requirements.txt in .venv, when missing
## (a stamp in the venv records which requirements it holds)
python-deps: libtorch $(VENV)/.derl-requirements

$(VENV)/.derl-requirements: requirements.txt
	$(call TIMED,python-deps) DERL_VENV=$(VENV) scripts/pip-install.sh -r requirements.txt
	cp requirements.txt $@

## python: the `derl` Python package (PyO3 + maturin), built as a wheel and
## installed into .venv. maturin builds in the workspace's target/ and, since
## python/Cargo.toml enables the features the test build enables, compiles only
## pyo3, numpy and the extension after `make test-rust`.
python: python-deps
	rm -f target/wheels/derl-*.whl
	$(TIME) $(TORCH_ENV) maturin build --release --quiet -m python/Cargo.toml -i $(VENV)/bin/python --out target/wheels
	$(VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --force-reinstall target/wheels/derl-*.whl

## derl-bin: the runtime's binary alone (`derl run` for the Python tests);
## `--workspace` for the same reason as in `derlc`
derl-bin: libtorch
	$(TORCH_ENV) cargo build --release --workspace --bin derl

## test-python: the Python package's tests (pytest), type check and format check
test-python: python derlc derl-bin
	$(MAKE) --no-print-directory test-python-run

# The Python checks over what is built (`make test` builds it first).
test-python-run: python-lint
	cd python && $(TIME) $(TORCH_ENV) DERLC=$(CURDIR)/target/release/derlc DERL_BIN=$(CURDIR)/target/release/derl pytest -q --durations=10

python-lint: python-deps
	cd python && $(VENV)/bin/ruff check --config pyproject.toml . ../examples/external && $(VENV)/bin/ruff format --config pyproject.toml --check . ../examples/external
	cd python && $(TIME) $(VENV)/bin/mypy

## demo: a small end-to-end DERL run on built-in defaults
demo: build
	./target/release/derlc check examples/language/tour.drl examples/household/*.drl
	./target/release/derl run examples/household/quick.toml --out runs/demo --force
	@echo; cat runs/demo/results.md; echo; echo "plots and checkpoints: runs/demo/"

## results: the evidence — `derl run` of the DERL and the DERL-pop search for outer
## seeds 0-4, then the table of docs/results.md (hours on 2 cores; re-runnable,
## resumes unfinished runs; see scripts/results.sh)
results: build
	scripts/results.sh

## bench: criterion benchmarks (checker, JIT, automaton) and the runtime's figures
## (inner_bench exits 1 when a default inner run costs more than its budget)
bench: libtorch
	$(TORCH_ENV) cargo bench --workspace
	$(TORCH_ENV) cargo run --release -p derl-runtime --example household_bench
	$(TORCH_ENV) cargo run --release -p derl-runtime --example inner_bench
	$(MAKE) bench-python

## bench-python: 10^6 rows through Reward.score vs the same scoring from Rust
bench-python: python derlc
	$(VENV)/bin/python python/bench/score_bench.py --derlc target/release/derlc

## baselines: the household baseline tables of docs/experiments.md (4 rewards x 3 seeds)
baselines: build
	scripts/baselines.sh examples/household/inner.toml 0 1 2
	scripts/baselines.sh examples/household/long.toml 0 1 2

## soundness: the long checker soundness campaign (>= 1 000 000 cases)
soundness:
	cargo test --release -p derl --test check_soundness -- --ignored --nocapture

## test-long: every long campaign: checker soundness and 2 x 10^6 automaton samples
test-long: soundness
	cargo test --release -p derl --test automaton_diff -- --ignored --nocapture

cargo-fuzz:
	@command -v cargo-fuzz > /dev/null || { $(TIME) cargo install cargo-fuzz --locked; }

## fuzz-smoke: each fuzz target for FUZZ_SECONDS (CI runs this); an input that
## takes over FUZZ_UNIT_TIMEOUT seconds is a failure (a slow unit, issue 17)
fuzz-smoke: cargo-fuzz
	@mkdir -p fuzz/corpus
	cd fuzz && $(TIME) $(FUZZ) build --sanitizer none
	@for t in $(FUZZ_TARGETS); do \
	  mkdir -p fuzz/corpus/$$t; cp -n tests/corpus/errors/*.drl examples/*/*.drl fuzz/regressions/*.drl fuzz/corpus/$$t/ 2>/dev/null || true; \
	  echo "fuzz $$t for $(FUZZ_SECONDS)s"; \
	  (cd fuzz && $(FUZZ) run --sanitizer none $$t corpus/$$t -- -max_total_time=$(FUZZ_SECONDS) -timeout=$(FUZZ_UNIT_TIMEOUT) -max_len=4096 2>&1 | tail -3) || exit 1; \
	done

## fuzz: a long campaign by hand: make fuzz TARGET=parse FUZZ_SECONDS=3600
fuzz: cargo-fuzz
	cd fuzz && $(FUZZ) run $(TARGET) -- -max_total_time=$(FUZZ_SECONDS)

lint:
	cargo fmt --all -- --check
	$(TORCH_ENV) cargo clippy --workspace --all-targets -- -D warnings

fmt:
	cargo fmt --all

clean:
	cargo clean
