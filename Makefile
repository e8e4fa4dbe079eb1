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

.PHONY: venv demo test test-busy test-all lint docs docs-check rosdoc2 study validation bench bench-compare clean

venv: $(STAMP)

$(STAMP): setup.py package.xml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --upgrade pip
	$(BIN)/pip install -e '.[ros,viewer,fleet,parquet,test]'
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/vt-dynamics demo $(ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest -q --durations=15 test $(ARGS)

# The suite with one core kept busy by a busy loop, as on a shared CI machine.
test-busy: $(STAMP)
	@bash -c 'while :; do :; done' & busy=$$!; \
	$(MAKE) test; status=$$?; kill $$busy; exit $$status

# Everything, including the long soak and the colcon build.
test-all: $(STAMP)
	$(BIN)/python -m pytest -q test -m 'soak or not soak' $(ARGS)

lint: $(STAMP)
	$(BIN)/python -m pytest -q test/test_flake8.py test/test_pep257.py

# The documentation: regenerate the pages made from the code (doc/generate.py), then the
# same HTML that `rosdoc2 build --package-path .` makes, with every warning an error.
DOCS_STAMP := $(VENV)/.docs-installed

$(DOCS_STAMP): $(STAMP)
	$(BIN)/pip install -e '.[docs]'
	touch $(DOCS_STAMP)

docs: $(DOCS_STAMP)
	$(BIN)/python doc/generate.py
	$(BIN)/sphinx-build -W --keep-going -b html doc doc/_build/html $(ARGS)
	@echo 'docs: doc/_build/html/index.html'

# The same pages built the ROS 2 way (rosdoc2 from the package index, run from .venv/bin: it
# calls sphinx-apidoc by name). Output: docs_output/vt_dynamics/index.html. Its build folders
# are marked AMENT_IGNORE so that the linters (test_flake8) skip its generated conf.py.
rosdoc2: $(DOCS_STAMP)
	$(BIN)/python -c 'import rosdoc2' 2>/dev/null || $(BIN)/pip install rosdoc2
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
