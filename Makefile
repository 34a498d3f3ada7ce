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
	@touch $(STAMP)

lint: venv
	$(BIN)/ruff check .

typecheck: venv
	$(BIN)/mypy

pytest: venv
	$(BIN)/python -m pytest

test: lint typecheck pytest

# Until the full teleoperation demo lands, the demo is the plant characterisation and the
# paper's four Fig. 7 experiments, run offline.
demo: venv
	$(BIN)/dlr-hand plant-report
	for experiment in fig7a fig7b fig7c fig7d; do \
		$(BIN)/dlr-hand experiment $$experiment --offline || exit 1; done

bench: venv
	$(BIN)/python -m bench

clean:
	rm -rf $(VENV) build install log .pytest_cache .mypy_cache .ruff_cache
