# make demo : set up (venv, install, build FMUs) and run the default cascade
# make test : set up, type-check and run the test suite (slow tests excluded; `make test-all` runs them)
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
INSTALLED := $(VENV)/.installed
FMU_DIR := build/fmus

.PHONY: demo test test-all fmus bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)

$(INSTALLED): pyproject.toml | $(PY)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test,trace,dask,interop,live]"
	touch $(INSTALLED)

# Rebuilds only when the staged sources' digest changed (forklift-cosim build --if-stale).
fmus: $(INSTALLED)
	$(VENV)/bin/forklift-cosim build --out $(FMU_DIR) --if-stale

demo: fmus
	$(VENV)/bin/forklift-cosim demo --fmu-dir $(FMU_DIR)

# The sources byte-compiled once (compileall skips what is current): the suite starts dozens of Python
# processes (campaign workers and launchers, CLI runs, C hosts), and with bytecode writing off
# (PYTHONDONTWRITEBYTECODE) each would compile the package again (~0.1 s of CPU each, measured).
PY_SOURCES := forklift_cosim orchestration controllers plant fmus tests tools

# mypy (configured in pyproject.toml), then pytest on 2 xdist workers (-n auto in addopts).
test: fmus
	$(VENV)/bin/mypy
	$(PY) -m compileall -q $(PY_SOURCES) || true  # a syntax error is pytest's to report
	FORKLIFT_COSIM_FMU_DIR=$(CURDIR)/$(FMU_DIR) $(PY) -m pytest

test-all: fmus
	$(PY) -m compileall -q $(PY_SOURCES) || true  # a syntax error is pytest's to report
	FORKLIFT_COSIM_FMU_DIR=$(CURDIR)/$(FMU_DIR) $(PY) -m pytest -m "slow or not slow"

bench: fmus
	for b in benchmarks/*.py; do echo "== $$b"; FORKLIFT_COSIM_FMU_DIR=$(CURDIR)/$(FMU_DIR) $(PY) $$b; done

clean:
	rm -rf build runs .pytest_cache
