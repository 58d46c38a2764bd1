# helixlab — every target installs into .venv first (plain pip, pinned by constraints.txt).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Debian's Chromium, for the browser panel's tests and bench (Playwright drives the real binary).
CHROMIUM := /usr/lib/chromium/chromium

.PHONY: setup run test bench lint clean

setup: $(STAMP) $(CHROMIUM)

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

# One test at a time by default: on this 2-core machine every parallel run tried flaked (the
# README says which). `make test TEST_WORKERS=2` runs them in parallel, tests that share a
# fixture on one worker and the wall-clock served ones one at a time (tests/conftest.py).
TEST_WORKERS ?= 0
test: setup
	$(BIN)/python -m pytest -n $(TEST_WORKERS) --dist loadgroup

bench: setup  # stdout is the JSON alone
	@$(BIN)/helixlab bench

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
