# Two commands do all the set-up on a fresh machine:
#   make train   — venv + install (torch pinned to the CPU build) + `amprl train` on the default clip
#   make test    — the same bootstrap plus the `warp` extra, then the linter (ruff) and the whole test suite
# ARGS="..." passes flags to `amprl train`; PYTEST_ARGS="..." to pytest.

PYTHON ?= python3
VENV   ?= .venv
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
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

proto: $(STAMP)   # regenerate amprl/v1/*_pb2*.py from proto/amprl/v1/*.proto (a test fails when they are stale)
	$(BIN)/python proto/generate.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis
