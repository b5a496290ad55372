# Two commands do all the set-up on a fresh machine:
#   make train   — venv + install (torch pinned to the CPU build) + `amprl train` on the default clip
#   make test    — the same bootstrap, then the linter (ruff) and the whole test suite
# ARGS="..." passes flags to `amprl train`; PYTEST_ARGS="..." to pytest.

PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.amprl-installed

.PHONY: setup train test proto clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

train: $(STAMP)
	$(BIN)/amprl train $(ARGS)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q $(PYTEST_ARGS)

proto: $(STAMP)   # regenerate amprl/v1/*_pb2*.py from proto/amprl/v1/*.proto (a test fails when they are stale)
	$(BIN)/python proto/generate.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache .hypothesis
