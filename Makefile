# helixlab — every target installs into .venv first (plain pip, pinned by constraints.txt).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Debian's Chromium, for the browser panel's tests and bench (Playwright drives the real binary).
CHROMIUM := /usr/lib/chromium/chromium

.PHONY: setup run test test-split bench lint clean

# The project's own bytecode, compiled once (pip compiles the dependencies'): without it every
# process (the rig, the API, each report and CLI run) compiles what it imports, when
# PYTHONDONTWRITEBYTECODE is set as it is on this machine: 0.5 s of the rig's 2.3 s of imports.
setup: $(STAMP) $(CHROMIUM)
	@$(BIN)/python -m compileall -q app drivers simulators

$(STAMP): pyproject.toml constraints.txt
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@$(BIN)/python -m pip install --quiet --disable-pip-version-check -c constraints.txt -e '.[dev]'
	@touch $(STAMP)

# Installed when missing and we are root; otherwise said, and the browser tests skip (or fail
# under CI=true).
$(CHROMIUM):
	@if [ "$$(id -u)" = 0 ]; then \
		apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
		apt-get install -y -qq --no-install-recommends chromium >/dev/null; \
	else \
		echo "Chromium is missing: 'sudo apt-get install chromium' for the browser tests" >&2; \
	fi

# The main job: the server on the simulated rig (http://127.0.0.1:8000, docs at /docs).
run: setup
	$(BIN)/helixlab serve

# The whole suite, one test at a time: CI's way, with no test beside another.
test: setup
	$(BIN)/python -m pytest

# The same tests in about 15 minutes instead of 21 (README, quick start): the wall-clock ones
# (marked realtime) one at a time at normal priority; the others beside them at nice 19 in two
# pytest-xdist workers, taking the CPU the first leave; their report is printed at the end.
# Not the default: beside the others, a wall-clock test missed in each of its two runs on clean clones.
BESIDE_LOG := .artifacts/tests-beside-the-wall-clock.log
test-split: setup
	@mkdir -p .artifacts
	@nice -n 19 $(BIN)/python -m pytest -m "not realtime" -n 2 --dist loadgroup \
		> $(BESIDE_LOG) 2>&1 & beside=$$!; \
	trap 'kill $$beside 2>/dev/null' INT TERM; \
	$(BIN)/python -m pytest -m realtime; realtime=$$?; \
	wait $$beside; beside=$$?; \
	echo "== the tests beside them, at nice 19 ($(BESIDE_LOG)):"; cat $(BESIDE_LOG); \
	exit $$((realtime || beside))

bench: setup  # stdout is the JSON alone
	@$(BIN)/helixlab bench

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
