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

.PHONY: venv demo test test-busy test-all lint study validation bench bench-compare clean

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

study: $(STAMP)
	$(BIN)/vt-dynamics study --out out/study $(ARGS)

# docs/validation.md is generated: the full Section 4 study against the paper (about 10 s).
validation: $(STAMP)
	$(BIN)/vt-dynamics study --out out/study --validation docs/validation.md

# Every benchmark; each writes its section of benchmarks/RESULTS.md (about 35 minutes).
bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(BIN)/python $$b || exit 1; done

# The regression guard: this checkout against baseline commits in the same run (ratios).
BASE ?= c9b4cb8 4a8d2db
bench-compare: $(STAMP)
	$(BIN)/python benchmarks/bench_compare.py $(foreach commit,$(BASE),--base $(commit)) $(ARGS)

clean:
	rm -rf build install log out .pytest_cache *.egg-info
