# corral — the README's two commands are `make demo` and `make test`; both set up first.
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
CHROMIUM := /usr/bin/chromium
DOCKER_COMPOSE := /usr/bin/docker-compose
GXX := /usr/bin/g++
PYTEST_ARGS ?=

.PHONY: setup demo lint docs docs-serve test test-fast bench figures clean

setup: $(STAMP) $(CHROMIUM) $(DOCKER_COMPOSE)

# Re-install only when the project's metadata changed (idempotent and quick otherwise). Then the
# ROS 2 interface packages PyPI lacks (tf2_msgs, corral_msgs) built into the venv for rclpy: about
# 6 s, under 1 s when they are there already (corral ros2-interfaces; docs/commands.md).
$(STAMP): pyproject.toml | $(GXX)
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,docs,ros2]'
	$(VENV)/bin/corral ros2-interfaces
	touch $(STAMP)

# corral ros2-interfaces compiles the rosidl generators' C and C++ (gcc, g++, Python's headers);
# CI machines may lack them. Needs root, as on CI.
$(GXX):
	DEBIAN_FRONTEND=noninteractive apt-get update
	DEBIAN_FRONTEND=noninteractive apt-get install -y gcc g++ python3-dev

# The browser tests drive Debian's chromium (Playwright's own browser download cannot work
# here); CI machines may lack it. Needs root, as on CI.
$(CHROMIUM):
	DEBIAN_FRONTEND=noninteractive apt-get update
	DEBIAN_FRONTEND=noninteractive apt-get install -y chromium

# tests/test_multihost.py validates the compose files with `docker-compose config`, which
# needs no engine: Debian's 1.29 (PyPI's does not build on Python 3.11). Needs root, as on CI.
$(DOCKER_COMPOSE):
	DEBIAN_FRONTEND=noninteractive apt-get update
	DEBIAN_FRONTEND=noninteractive apt-get install -y docker-compose

# The paper's scenario as processes in real time with the dashboard; corral up prints its
# URL with its token ("dashboard: http://127.0.0.1:8080/?token=..."). Runs for an hour; Ctrl-C stops every process.
# Quietly: the recipe's shell outlives the SIGINT (trap :) and takes corral up's 130 as the end
# it is, so make has no failed recipe to report (tests/test_first_hour.py).
demo: setup
	mkdir -p runs
	trap : INT; $(VENV)/bin/corral up topologies/paper-sim.toml --clock realtime --duration 3600 --run-dir runs/demo || [ $$? -eq 130 ]

# ruff (lint and format) and the layers (import-linter's contracts in pyproject.toml)
lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/lint-imports

# The documentation site (mkdocs.yml) into site/, offline, any warning an error (a link to a
# page, an anchor or an image that is not there; a page outside the nav; a docstring the API
# pages cannot render). NO_MKDOCS_2_WARNING: Material's banner about MkDocs 2, not a warning.
# Not --quiet: it drops the warnings before --strict counts them, and the build passes.
docs: setup
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict

# The site on http://127.0.0.1:8000, rebuilt on every change.
docs-serve: setup
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs serve

# Every test, in two runs that together are the whole suite (tests/conftest.py, tiers): the
# unit tier on both cores, then the process and browser tiers one at a time (they fly in real
# time and must not share the cores). Either run failing, or collecting nothing (exit 5), fails.
# Each prints its ten slowest tests, so CI's log shows where the suite's time goes.
test: lint docs
	$(PY) -m pytest -m unit -n 2 --durations=10 $(PYTEST_ARGS)
	$(PY) -m pytest -m "not unit" --durations=10 $(PYTEST_ARGS)

# A contributor's quick answer: the pure tests without the long sweeps (no process, no socket).
test-fast: setup
	$(PY) -m pytest -m "unit and not slow" -n 2 $(PYTEST_ARGS)

# Every figure the docs show, made again from real runs (docs/make_figures.py): the dashboard
# mid-flight in headless Chromium, corral plot's four of a corral sim recording, the two
# corral faults sweeps; figures.json says how and when. About 10 min on 2 cores, most of it
# the realtime link-delay sweep; run it with nothing else on the machine.
# tests/browser/test_figures.py runs the same script --quick and checks every image.
figures: setup
	$(PY) docs/make_figures.py --out docs/figures

bench: setup
	$(PY) bench/sim_speed.py

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis runs site
