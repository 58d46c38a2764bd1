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

# Two runs side by side (README, "The tests"): the wall-clock tests (marked realtime) one at a
# time at normal priority, as if alone; the others at nice 19 in two pytest-xdist workers,
# taking only the CPU the first leave. The second's report is printed when both are done.
BEHIND_LOG := .artifacts/tests-behind-the-wall-clock.log
test: setup
	@mkdir -p .artifacts
	@nice -n 19 $(BIN)/python -m pytest -m "not realtime" -n 2 --dist loadgroup \
		> $(BEHIND_LOG) 2>&1 & behind=$$!; \
	$(BIN)/python -m pytest -m realtime; realtime=$$?; \
	wait $$behind; behind=$$?; \
	echo "== the tests beside them, at nice 19 ($(BEHIND_LOG)):"; cat $(BEHIND_LOG); \
	exit $$((realtime || behind))

bench: setup  # stdout is the JSON alone
	@$(BIN)/helixlab bench

lint: setup
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
