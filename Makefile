# One command for the main job (make demo), one for the tests (make test).
# Both create or reuse the virtual environment in .venv by themselves.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Loopback-only DDS discovery: the demo and the tests never talk to other machines.
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export MPLBACKEND ?= Agg

.PHONY: venv demo test test-fast test-busy test-all lint study validation bench clean

venv: $(STAMP)

$(STAMP): setup.py package.xml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e '.[ros,viewer,fleet,parquet,test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/vt-dynamics demo $(ARGS)

# The tests live in tiers (test/conftest.py marks them by folder): unit/ (no ROS), ros/ (live
# nodes over DDS), system/ (demo, chains, colcon, Dask, netns), lint/. `make test` runs them all
# on 2 pytest-xdist workers (each worker has its own ROS domain ids; a test file stays on one
# worker, so its module fixtures are built once), then the `timing` tests (real-time pace, CPU
# share) alone; the 15 slowest of both runs are printed at the end.
PYTEST := $(BIN)/python -m pytest
PARALLEL := -n 2 --dist loadfile
DURATIONS := $(abspath $(VENV))/test-durations.json

test: $(STAMP)
	@rm -f $(DURATIONS); status=0; \
	VT_DYNAMICS_DURATIONS_FILE=$(DURATIONS) $(PYTEST) -q $(PARALLEL) \
	    -m '$(SELECT) and not timing' test $(ARGS) || { s=$$?; [ $$s = 5 ] || status=$$s; }; \
	VT_DYNAMICS_DURATIONS_FILE=$(DURATIONS) VT_DYNAMICS_SLOWEST=15 $(PYTEST) -q \
	    -m '$(SELECT) and timing' test $(ARGS) || { s=$$?; [ $$s = 5 ] || status=$$s; }; \
	exit $$status
SELECT ?= not soak

# The unit tier without its `slow` checks (long simulated runs): about a minute.
test-fast: $(STAMP)
	$(PYTEST) -q $(PARALLEL) --durations=15 -m 'unit and not slow' test/unit $(ARGS)

# The suite with one core kept busy by a busy loop, as on a shared CI machine.
test-busy: $(STAMP)
	@bash -c 'while :; do :; done' & busy=$$!; \
	$(MAKE) test; status=$$?; kill $$busy; exit $$status

# Everything, including the long soak and the colcon build.
test-all: $(STAMP)
	$(MAKE) test SELECT='(soak or not soak)'

lint: $(STAMP)
	$(PYTEST) -q test/lint

study: $(STAMP)
	$(BIN)/vt-dynamics study --out out/study $(ARGS)

# docs/validation.md is generated: the full Section 4 study against the paper (about 10 s).
validation: $(STAMP)
	$(BIN)/vt-dynamics study --out out/study --validation docs/validation.md

# Every benchmark; each writes its section of benchmarks/RESULTS.md (about 35 minutes).
bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

clean:
	rm -rf build install log out .pytest_cache *.egg-info
