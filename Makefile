# Two commands do all the set-up on a fresh machine:
#   make train   — venv + install (torch pinned to the CPU build) + `amprl train` on the default clip
#   make test    — the same bootstrap plus the `warp` extra, then the linter (ruff) and the whole test suite
# ARGS="..." passes flags to `amprl train`; PYTEST_ARGS="..." to pytest; TEST_JOBS=N runs the test files on N
# pytest-xdist workers (a file's tests stay on one worker, so a module's fixture is built once; default 2, one per
# core of the 2-core box: TESTING.md), TEST_JOBS=0 in this one process.

PYTHON ?= python3
VENV   ?= .venv
TEST_JOBS ?= 2
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.amprl-installed
WARP   := $(VENV)/.amprl-warp-installed

.PHONY: setup train test proto clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

# the tests also cover env.backend=warp, on Warp's CPU device: they add the `warp` extra (mujoco-warp)
$(WARP): $(STAMP)
	$(BIN)/pip install --quiet -e '.[test,warp]'
	touch $(WARP)

setup: $(STAMP)

train: $(STAMP)
	$(BIN)/amprl train $(ARGS)

test: $(WARP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n $(TEST_JOBS) --dist loadfile $(PYTEST_ARGS)

proto: $(STAMP)   # regenerate amprl/v1/*_pb2*.py from proto/amprl/v1/*.proto (a test fails when they are stale)
	$(BIN)/python proto/generate.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis
