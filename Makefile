# orthosis: build, test and run. `make help` lists the targets (each documented by its `## ` comment).
#
# A fresh clone needs nothing but the machine's Rust toolchain and Python >= 3.11: `make test`
# creates .venv, installs the Python requirements listed in pyproject.toml, builds the extension with
# optimizations into it, and runs every test.

SHELL := bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := help
MAKEFLAGS += --no-builtin-rules --warn-undefined-variables

PYTHON ?= python3
CARGO ?= cargo
VENV := .venv
PY := $(VENV)/bin/python
# In CI the lock files must be up to date: cargo fails instead of rewriting them.
CI ?=
CARGO_LOCKED := $(if $(filter true 1 yes,$(CI)),--locked,)
# `cargo test` runs in the dev/test profile, which .cargo/config.toml tunes (our crates at opt-level 1,
# the numeric dependencies at 2, the rest at 0): measured on 2 cores, that costs less build + run
# time than opt-level 0, opt-level 1 or `--release`; the numbers are in .cargo/config.toml.
# `make test CARGO_TEST_PROFILE=--release` runs the Rust tests optimized like the extension.
CARGO_TEST_PROFILE ?=
# cargo test and clippy configure pyo3 for the venv's interpreter, the one maturin builds the
# extension for, rather than whichever python3 comes first on PATH.
export PYO3_PYTHON := $(CURDIR)/$(VENV)/bin/python

# The extension module that `maturin develop` puts beside the Python sources.
EXT_SUFFIX := $(shell $(PYTHON) -c 'import sysconfig; print(sysconfig.get_config_var("EXT_SUFFIX"))')
CORE_SO := python/orthosis/_core$(EXT_SUFFIX)
RUST_SOURCES := Cargo.toml Cargo.lock $(shell find crates -name '*.rs' -o -name Cargo.toml -o -name build.rs 2>/dev/null)
VENV_STAMP := $(VENV)/.stamp-requirements
LINT_PY_DIRS := $(wildcard python tests hil benchmarks)

.PHONY: help venv dev wheel test test-rust test-python nostd nopanic locks sync-locks gate valgrind lint run simulate \
	bench clean distclean

help: ## Show this help
	@echo "usage: make TARGET"
	@grep -hE '^[a-zA-Z0-9_-]+:.*## ' $(MAKEFILE_LIST) \
		| awk 'BEGIN {FS = ":.*## "}; {printf "  \033[36m%-12s\033[0m %s\n", $$1, $$2}'

# --- Python environment ----------------------------------------------------------------------------

venv: $(VENV_STAMP) ## Create .venv with maturin and the runtime + dev requirements of pyproject.toml

# The requirement list is read from pyproject.toml (build-system, dependencies, dev extras), so it
# is written down once. Reinstalls only when pyproject.toml changes.
$(VENV_STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -c 'import tomllib; p = tomllib.load(open("pyproject.toml", "rb")); \
		print("\n".join(p["build-system"]["requires"] + p["project"]["dependencies"] \
		+ p["project"]["optional-dependencies"]["dev"]))' > $(VENV)/requirements-dev.txt
	$(PY) -m pip install --quiet -r $(VENV)/requirements-dev.txt
	@touch $@

# --- Build -----------------------------------------------------------------------------------------

dev: $(CORE_SO) ## Build the extension (release) and install orthosis into .venv (editable)

# Rebuilds when a Rust source, a Cargo manifest, the lock file or pyproject.toml changes. The Python
# sources are installed editable (a .pth file), so editing them needs no rebuild.
$(CORE_SO): $(VENV_STAMP) $(RUST_SOURCES) pyproject.toml
	VIRTUAL_ENV=$(CURDIR)/$(VENV) PATH=$(CURDIR)/$(VENV)/bin:$$PATH \
		$(VENV)/bin/maturin develop --release $(CARGO_LOCKED)
	@test -f $@ || { echo "maturin develop did not produce $@" >&2; exit 1; }
	@touch $@

wheel: $(VENV_STAMP) ## Build a release wheel into target/wheels and list what it ships
	$(VENV)/bin/maturin build --release $(CARGO_LOCKED) --out target/wheels
	$(PY) -c 'import sys, zipfile, glob; w = sorted(glob.glob("target/wheels/orthosis-*.whl"))[-1]; \
		print(w); [print("  " + n) for n in zipfile.ZipFile(w).namelist()]'

# --- Tests -----------------------------------------------------------------------------------------

test: dev valgrind ## Run every test: cargo test, the no_std and no-panic checks, the instruction gate, pytest
	$(MAKE) --no-print-directory test-rust
	$(MAKE) --no-print-directory nostd
	$(MAKE) --no-print-directory nopanic
	$(MAKE) --no-print-directory gate
	$(MAKE) --no-print-directory test-python

test-rust: ## Run the Rust tests of the workspace
	$(CARGO) test --workspace $(CARGO_TEST_PROFILE) $(CARGO_LOCKED)

test-python: dev ## Run the Python tests (pytest, configured in pyproject.toml)
	$(PY) -m pytest

# A cdylib exporting only Estimator::step and Node::cycle, with panic=abort, LTO and a panic handler
# that calls an undefined symbol (linked with --no-undefined): any panic path the optimizer cannot
# remove from the step path fails the link.
nopanic: ## Prove at link time that no panic is reachable from the step path (checks/nopanic)
	$(CARGO) build --manifest-path checks/nopanic/Cargo.toml --release --target-dir target/nopanic $(CARGO_LOCKED)

# A #![no_std] binary outside the workspace links the core with default features off and runs a few
# checks on it (exit code 0 = all passed). With its own panic handler, std sneaking into the core
# (or a dependency's std feature) is a duplicate `panic_impl` lang item and the build fails. Built
# alone with panic=abort (its own profile), never with the workspace, whose Python extension must
# unwind.
nostd: locks ## Prove the core builds and links without std (checks/nostd)
	$(CARGO) build --manifest-path checks/nostd/Cargo.toml --release --target-dir target/nostd $(CARGO_LOCKED)
	target/nostd/release/orthosis-nostd-check

# The checks/ crates are workspaces of their own with their own Cargo.lock; they must build the
# dependency versions the product ships.
CHECK_MANIFESTS := $(wildcard checks/*/Cargo.toml)
locks: ## Check that the checks/ crates' lock files pin the workspace's versions
	$(PYTHON) checks/nostd/same_versions.py Cargo.lock $(wildcard checks/*/Cargo.lock)

sync-locks: ## Rewrite the checks/ crates' lock files from the workspace's Cargo.lock
	for m in $(CHECK_MANIFESTS); do \
		cp Cargo.lock $$(dirname $$m)/Cargo.lock; \
		$(CARGO) metadata --manifest-path $$m --format-version 1 > /dev/null; \
	done

# valgrind (callgrind) counts the core's instructions for the benchmark gate; it comes with the
# machine, and is installed from Debian's packages where it does not.
valgrind: ## Install valgrind with apt-get if it is missing
	@command -v valgrind >/dev/null || { \
		echo "valgrind not found: installing it with apt-get"; \
		sudo=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
		$$sudo apt-get update -qq && $$sudo apt-get install -y -qq valgrind; }
	@valgrind --version

lint: dev ## rustfmt check, clippy (warnings denied), ruff, mypy and the stub check
	$(CARGO) fmt --all --check
	$(CARGO) clippy --workspace --all-targets $(CARGO_LOCKED) -- -D warnings
	$(CARGO) fmt --manifest-path checks/nostd/Cargo.toml --check
	$(CARGO) clippy --manifest-path checks/nostd/Cargo.toml --release --target-dir target/nostd $(CARGO_LOCKED) -- -D warnings
	$(CARGO) fmt --manifest-path checks/nopanic/Cargo.toml --check
	$(CARGO) clippy --manifest-path checks/nopanic/Cargo.toml --release --target-dir target/nopanic $(CARGO_LOCKED) -- -D warnings
	$(VENV)/bin/ruff check $(LINT_PY_DIRS)
	$(PY) -m mypy python/orthosis
	$(PY) -m mypy.stubtest orthosis._core

# --- Run -------------------------------------------------------------------------------------------

run: dev ## The demo: cop-step sit-to-stand over CAN, paced, closed loop: tables, figure, log in out/
	$(PY) -m hil run --scenario cop-step --paced --closed-loop --log out/hil-cop-step.blf --out out

simulate: dev ## The paper's four experiments offline: table, claims, figures and out/metrics.json
	$(PY) -m orthosis simulate --scenario all --out out

# Everything of issue 6 in one run (about 3 minutes on 2 cores): the Rust core timed step by step
# (also under chrt -f where permitted), callgrind counts, Python single step and batch, the filterpy
# and numpy baselines, the soft-HIL rig when hil/ exists. BENCH_ARGS passes options to run.py
# (`python benchmarks/run.py --help`), e.g. BENCH_ARGS="--no-hil".
BENCH_ARGS ?=
bench: dev valgrind ## Run the benchmarks (benchmarks/run.py): BENCHMARKS.md and bench.json
	$(PY) benchmarks/run.py $(BENCH_ARGS)
	$(PY) benchmarks/recordings.py

# The deterministic regression gate of issue 6: callgrind's instruction count per step of the bundle
# and of the node's per-cycle call (release build) against benchmarks/budget.json. It fails, never
# skips, when valgrind is missing; `python benchmarks/gate.py --update` sets a new budget.
gate: $(VENV_STAMP) valgrind ## Instruction-count gate: callgrind counts of the core step within benchmarks/budget.json
	$(PY) benchmarks/gate.py

# --- Cleaning --------------------------------------------------------------------------------------

clean: ## Remove build outputs, caches and out/ (keeps .venv)
	$(CARGO) clean
	rm -rf out python/orthosis/_core*.so python/orthosis/_core*.pyd .pytest_cache .mypy_cache \
		.ruff_cache .hypothesis checks/*/target
	find . -path ./$(VENV) -prune -o -name __pycache__ -type d -print0 | xargs -0 rm -rf

distclean: clean ## Also remove .venv
	rm -rf $(VENV)
