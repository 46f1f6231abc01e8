# Every target makes its own virtual environment (.venv) on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup demo test test-fast bench plots fmus clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

## main job: a short demonstration simulation that prints a summary
demo: $(STAMP)
	$(BIN)/python -m cosim.demo

## the test suite (what CI runs)
test: $(STAMP)
	$(BIN)/python -m pytest -q

## models-only tier (< 60 s): no FMU build, no fmpy, no co-simulation; tests marked fmu or slow
## are left out, and tests/conftest.py fails the run if the tier imports fmpy/cosim/build_fmu
FAST_TESTS = tests/test_units_machines.py tests/test_hyd_*.py tests/test_modes_*.py tests/test_beam_*.py \
	tests/test_ctrl_*.py tests/test_plant_*.py tests/test_fmu_dutycycle.py
test-fast: $(STAMP)
	IMHYD_TEST_TIER=fast $(BIN)/python -m pytest -q -m "not fmu and not slow" $(FAST_TESTS)

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_actuator.py

clean:
	rm -rf $(VENV) build .pytest_cache
