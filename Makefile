# make demo : set up (venv from uv.lock, build FMUs) and run the default cascade
# make test : set up, check the lock, type-check and run the test suite (slow tests excluded; `make test-all` runs them)
# make test-python : the suite on the Python FMUs (`build --kind python`) instead of the native twins
# make lock : re-resolve uv.lock after a change to pyproject.toml (UPGRADE=1: newest versions allowed)
#
# PYTHON picks the interpreter (3.11, 3.12 or 3.13): `make test PYTHON=/path/to/python3.12`. The venv is
# made again when it holds another interpreter. Nothing but this Python, a C compiler and make is needed:
# the first step installs the pinned uv (tools/uv-requirements.txt, hashed) into .tools/, and uv installs
# everything else at the versions of uv.lock.
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
TOOLS := .tools
UV := $(TOOLS)/bin/uv
FMU_DIR := build/fmus
PYTHON_FMU_DIR := build/fmus-python
# uv: the project's venv is .venv, interpreters are the machine's own (never downloaded).
export UV_PROJECT_ENVIRONMENT := $(VENV)
export UV_PYTHON_DOWNLOADS := never
# uv trusts the machine's certificate store, as pip, git and curl do (a site's or a proxy's CA included);
# its own bundled roots fail behind such a proxy (measured: 'invalid peer certificate: UnknownIssuer').
export UV_SYSTEM_CERTS := 1
# Bytecode is written (an environment's PYTHONDONTWRITEBYTECODE is lifted here): uv installs the venv
# without .pyc files, and the suite starts dozens of Python processes (xdist workers, campaign
# workers and launchers, CLI runs, C hosts), each of which would otherwise compile numpy's, scipy's,
# matplotlib's and the package's sources again (3 of the slowest test modules: 57 -> 39 s of CPU, measured).
unexport PYTHONDONTWRITEBYTECODE

.PHONY: demo test test-all test-python fmus fmus-python bench lock lock-check sync clean

$(UV): tools/uv-requirements.txt
	$(PYTHON) -m venv $(TOOLS)
	$(TOOLS)/bin/python -m pip install --quiet --disable-pip-version-check --require-hashes --no-deps \
		-r tools/uv-requirements.txt
	touch $(UV)

# One clear line when pyproject.toml changed without `make lock` (uv says it in five).
lock-check: $(UV)
	@out=$$($(UV) lock --check 2>&1) || { \
		cause=$$(printf '%s\n' "$$out" | sed -n 's/^ *cause: //p' | head -n 1); \
		echo "error: uv.lock does not match pyproject.toml ($${cause:-see 'uv lock --check'}): run 'make lock' and commit uv.lock" >&2; \
		exit 1; }

# Every extra (the test, type-check, trace, dask, interop and live tools), at the locked versions only.
sync: lock-check
	$(UV) sync --locked --all-extras --quiet --python $(PYTHON)

lock: $(UV)
	$(UV) lock $(if $(UPGRADE),--upgrade)

# Rebuilds only when the staged sources' digest changed (forklift-cosim build --if-stale).
fmus: sync
	$(VENV)/bin/forklift-cosim build --out $(FMU_DIR) --if-stale

# Every model as its Python FMU (the reference the native twins are tested against).
fmus-python: sync
	$(VENV)/bin/forklift-cosim build --kind python --out $(PYTHON_FMU_DIR) --if-stale

demo: fmus
	$(VENV)/bin/forklift-cosim demo --fmu-dir $(FMU_DIR)

# mypy on the package under its import names (tools/typecheck.py), then pytest on 2 xdist workers
# (-n auto in addopts).
test: fmus
	$(PY) tools/typecheck.py
	FORKLIFT_COSIM_FMU_DIR=$(CURDIR)/$(FMU_DIR) $(PY) -m pytest

test-all: fmus
	FORKLIFT_COSIM_FMU_DIR=$(CURDIR)/$(FMU_DIR) $(PY) -m pytest -m "slow or not slow"

# The suite on the Python FMUs (tests/native skips: it needs the native build).
test-python: fmus-python
	FORKLIFT_COSIM_FMU_DIR=$(CURDIR)/$(PYTHON_FMU_DIR) $(PY) -m pytest

bench: fmus
	for b in benchmarks/*.py; do echo "== $$b"; FORKLIFT_COSIM_FMU_DIR=$(CURDIR)/$(FMU_DIR) $(PY) $$b; done

clean:
	rm -rf build runs .pytest_cache
