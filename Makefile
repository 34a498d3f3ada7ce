# Two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: venv test lint typecheck pytest demo bench clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -r requirements.txt
	$(BIN)/python -m pip install --quiet --no-deps -e .
	$(BIN)/python -m dlr_hand_control.kernels
	@touch $(STAMP)

lint: venv
	$(BIN)/ruff check .

typecheck: venv
	$(BIN)/mypy

# ROS-free tests in one process; each module with ROS process tests in a pytest process of its
# own, so that no DDS participant, thread or subscription of one module's harnesses outlives it
# into the timing of the next (alone, a module's realtime tests pass where, late in one long
# process, they were starved). Exit code 5 = no ros test in that module.
ROS_TEST_MODULES = $(shell grep -l 'mark\.ros' test/test_*.py)

pytest: venv
	$(BIN)/python -m pytest -m 'not ros'
	@status=0; for module in $(ROS_TEST_MODULES); do \
	    $(BIN)/python -m pytest -m ros $$module; code=$$?; \
	    if [ $$code -ne 0 ] && [ $$code -ne 5 ]; then status=1; echo "FAILED MODULE: $$module"; fi; \
	done; exit $$status

test: lint typecheck pytest

# The main job: the teleoperated hand, recorded and analysed (see README.md).
demo: venv
	$(BIN)/dlr-hand demo

# Issue 8: every benchmark case beside its baseline (about 8 minutes on a quiet machine); writes
# bench/results.json and regenerates docs/benchmarks.md. Extra options: make bench BENCH_ARGS=...
bench: venv
	$(BIN)/python -m bench.run $(BENCH_ARGS)

clean:
	rm -rf $(VENV) build install log .pytest_cache .mypy_cache .ruff_cache
