# Two entry points, each doing all of its own setup on a fresh Debian machine (as root):
#   make run   - build the stimuli and serve the survey (spinestudy run; Ctrl-C stops it)
#   make test  - run the whole test suite (what CI runs), on TEST_WORKERS pytest-xdist workers
#   make test-fast - the quick loop while coding: no slow, PostgreSQL or browser tests
#   make lint  - the static checks CI runs before the tests (LINTERS below; config in pyproject.toml)
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
SYSTEM_PACKAGES := libosmesa6 chromium postgresql nginx python3-venv
INSTALLED := $(VENV)/.installed
PYTEST_ARGS ?=
# pytest-xdist workers; a test module stays on one worker (--dist loadfile), so its module fixtures are built once;
# the modules start in tests/conftest.py's order (longest first), which --no-loadscope-reorder keeps
TEST_WORKERS ?= 2
PYTEST := $(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadfile --no-loadscope-reorder
FAST_TESTS := not slow and not postgres and not browser
# pytest keeps its rewritten test modules in __pycache__ (every xdist worker and every later run reuses them);
# an environment that forbids bytecode files would make each worker rewrite every module again
unexport PYTHONDONTWRITEBYTECODE
# one target per static check; `make lint` runs them all (add a checker: a lint-NAME target and its name here)
LINTERS := lint-imports lint-ruff lint-types

.PHONY: run test test-fast lint $(LINTERS) setup system clean

run: setup
	$(BIN)/spinestudy run

# --durations=30: CI's output names the slowest tests, where the suite's time goes
test: setup
	SPINESTUDY_TEST_POSTGRES_URL=$$(bash scripts/postgres.sh) $(PYTEST) --durations=30 $(PYTEST_ARGS)

# needs neither PostgreSQL nor Chromium, so it runs on a machine with only the virtualenv
test-fast: setup
	$(PYTEST) -m "$(FAST_TESTS)" $(PYTEST_ARGS)

lint: $(LINTERS)

# the layers of docs/architecture.md and "no click in library code" ([tool.importlinter] in pyproject.toml)
lint-imports: setup
	$(BIN)/lint-imports

# ruff's lint rules and its formatter's verdict
lint-ruff: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# mypy: every package checked, strict on sim, analysis, contracts and spinestudy
lint-types: setup
	$(BIN)/mypy

setup: system $(INSTALLED)

# install only what is missing, so a prepared machine is not touched
system:
	@missing=""; \
	for p in $(SYSTEM_PACKAGES); do \
		dpkg-query -W -f='$${Status}' "$$p" 2>/dev/null | grep -q "install ok installed" || missing="$$missing $$p"; \
	done; \
	if [ -n "$$missing" ]; then \
		echo "installing system packages:$$missing"; \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq $$missing; \
	fi

$(INSTALLED): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	touch $@

clean:
	rm -rf $(VENV) .pytest_cache
