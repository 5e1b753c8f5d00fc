# Berth: `make demo` sets up and runs the main job; `make test` sets up and runs the tests.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.berth-installed
FMU_DIR := build/fmus
FMU_STAMP := $(FMU_DIR)/.built
FMU_SOURCES := $(wildcard fmus/*.py) $(wildcard fmus/data/*.toml) $(wildcard fmus/systems/*/*) $(wildcard fmus/native/*.py) $(wildcard fmus/native/src/*)
PYTEST_ARGS ?=

.PHONY: setup fmus demo demo-clipper browser test test-fast clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	-$(VENV)/bin/rerun analytics disable >/dev/null 2>&1
	touch $(STAMP)

setup: $(STAMP)

$(FMU_STAMP): $(STAMP) $(FMU_SOURCES)
	$(PY) -m berth.cli build-fmus --dest $(FMU_DIR)
	touch $(FMU_STAMP)

fmus: $(FMU_STAMP)

# The main job: the milliAmpere docks at the quay (planner + DP controller + FMU), into runs/demo. Then the
# other shipped demos, each into its own runs/demo-* folder; a line per run, then each run's figures
# (runs/demo*/figures/*.png, ~2 s a run).
DEMOS := milliampere_station_keeping clipper_station_keeping clipper_open_harbor milliampere_thrusters_wind

demo: fmus
	$(PY) -m berth.cli run scenarios/milliampere_open_harbor.toml --out runs/demo --run-id demo
	@for s in $(DEMOS); do \
	  $(PY) -m berth.cli run scenarios/$$s.toml --out runs/demo-$$s --run-id demo-$$s || exit $$?; \
	done
	@$(PY) -m orchestrator.report runs/demo $(addprefix runs/demo-,$(DEMOS))
	@for d in runs/demo $(addprefix runs/demo-,$(DEMOS)); do \
	  echo "figures of $$d (berth review $$d --png):"; \
	  $(PY) -m berth.cli review $$d --png || exit $$?; \
	done

# Debian's chromium and chromium-driver for the browser test of `berth review --web`
# (tests/integration/test_review.py; skipped where they are missing). Installed when absent and apt-get can
# (root); a machine where it cannot still runs every other test.
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || \
	  { DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium chromium-driver >/dev/null 2>&1 || \
	    { apt-get update -qq >/dev/null 2>&1 && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium \
	      chromium-driver >/dev/null 2>&1; } || \
	    echo "make browser: could not install chromium and chromium-driver (apt-get, as root): the browser test is skipped"; }

# Two pytest-xdist workers for every test whose outcome does not depend on wall time (unit tests, lockstep runs:
# their trajectories are the same on a loaded machine); then the `serial` ones (watchdogs, signals, timeouts, and
# the tests that run their own pool) one at a time, so nothing competes with them for the two cores.
test: fmus browser
	$(PY) -m pytest -n 2 -m "not serial" $(PYTEST_ARGS)
	$(PY) -m pytest -m serial $(PYTEST_ARGS)

test-fast: fmus
	$(PY) -m pytest -n 2 -m "not serial and not slow" $(PYTEST_ARGS)
	$(PY) -m pytest -m "serial and not slow" $(PYTEST_ARGS)

clean:
	rm -rf build runs
