# hato: `make demo` runs the main job in simulation, `make test` runs the test suite.
# Both set everything up first: system packages (apt, when missing) and .venv/ in the repo root.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
PYTHON ?= python3
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: setup demo test lint bench clean system-deps

setup: $(STAMP)

# System libraries: EGL/OSMesa for offscreen MuJoCo rendering on a CPU, libusb for RealSense.
system-deps:
	@bash scripts/install_system_deps.sh

$(STAMP): pyproject.toml scripts/install_system_deps.sh
	@bash scripts/install_system_deps.sh
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet torch==2.13.0
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

# make demo [TASK=block_stacking] [FULL=1] [RESUME=1|RESUME=<run-id>]: demonstrate, learn,
# deploy, evaluate, each run in data/demo/<task>/<run-id>/; RESUME=1 continues the latest run,
# skipping its finished stages (hato demo --help)
TASK ?= slippery_handover
demo: $(STAMP)
	$(VENV)/bin/hato demo --task $(TASK)$(if $(FULL), --full,)$(if $(filter 1,$(RESUME)), --resume,$(if $(RESUME), --resume $(RESUME),))

test: $(STAMP)
	$(PY) -m pytest -q --durations=15 tests

lint: $(STAMP)
	$(VENV)/bin/ruff check src hato_teleop hato_drivers hato_policy hato_sim tests bench

# Every benchmark in bench/ (or BENCH="bench/a.py bench/b.py"), after installing what they need
# (the bench extra: dm_control for the IK comparison). Each prints one JSON object as its last
# line; a failing benchmark is named and the target fails after the others have run.
BENCH ?= $(sort $(wildcard bench/*.py))
BENCH_STAMP := $(VENV)/.bench-installed

$(BENCH_STAMP): $(STAMP)
	$(PY) -m pip install --quiet -e '.[dev,bench]'
	@touch $(BENCH_STAMP)

bench: $(BENCH_STAMP)
	@failed=""; for b in $(BENCH); do \
	  echo "== $$b"; \
	  nice -n 5 $(PY) $$b || failed="$$failed $$b"; \
	done; \
	if [ -n "$$failed" ]; then echo "make bench: failed:$$failed" >&2; exit 1; fi

clean:
	rm -rf $(VENV) build install log .pytest_cache
