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

.PHONY: venv demo test test-fast test-busy test-all lint docs docs-check rosdoc2 study validation bench bench-compare clean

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
PARALLEL := -n 2 --dist loadfile --no-loadscope-reorder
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

# The documentation: regenerate the pages made from the code (doc/generate.py), then the
# same HTML that `rosdoc2 build --package-path .` makes, with every warning an error.
DOCS_STAMP := $(VENV)/.docs-installed

$(DOCS_STAMP): $(STAMP)
	$(BIN)/pip install -e '.[docs]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(BIN)/python doc/generate.py
	rm -rf doc/api/_autosummary  # generated per build: no page of a module that has gone
	$(BIN)/sphinx-build -W --keep-going -b html doc doc/_build/html $(ARGS)
	@echo 'docs: doc/_build/html/index.html'

# The same pages built the ROS 2 way (rosdoc2 from the package index, run from .venv/bin: it
# calls sphinx-apidoc by name). Output: docs_output/vt_dynamics/index.html. Its build folders
# are marked AMENT_IGNORE so that the linters (test_flake8) skip its generated conf.py.
rosdoc2: $(DOCS_STAMP)
	$(BIN)/python -c 'import rosdoc2' 2>/dev/null || $(BIN)/pip install rosdoc2
	rm -rf docs_build  # rosdoc2 keeps the pages of modules that have gone (stale autosummary)
	PATH=$(abspath $(BIN)):$$PATH $(BIN)/rosdoc2 build --package-path . $(ARGS)
	touch docs_build/AMENT_IGNORE docs_output/AMENT_IGNORE cross_reference/AMENT_IGNORE
	@echo 'rosdoc2: docs_output/vt_dynamics/index.html'

# Fails when a generated page or README block is stale (test/test_docs.py runs the same).
docs-check: $(STAMP)
	$(BIN)/python doc/generate.py --check

study: $(STAMP)
	$(BIN)/vt-dynamics study --out out/study $(ARGS)

# doc/validation.md is generated: the full Section 4 study against the paper (about 10 s).
validation: $(STAMP)
	$(BIN)/vt-dynamics study --out out/study --validation doc/validation.md

# Every benchmark; each writes its section of benchmarks/RESULTS.md (about 35 minutes).
bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

# The regression guard: this checkout against baseline commits in the same run (ratios).
BASE ?= c9b4cb8 4a8d2db
bench-compare: $(STAMP)
	$(BIN)/python benchmarks/bench_compare.py $(foreach commit,$(BASE),--base $(commit)) $(ARGS)

clean:
	rm -rf build install log out .pytest_cache *.egg-info doc/_build doc/api/_autosummary \
		docs_build docs_output cross_reference
