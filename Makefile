# The front door.  Every target creates .venv on first use, so a fresh machine
# needs nothing but Python 3.10+.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-dev

.PHONY: test lint format bench install clean serve openapi fuzz

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

PORT   ?= 8000
HOST   ?= 0.0.0.0

$(STAMP): pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e '.[dev,bench]'
	touch $(STAMP)

install: $(STAMP)

lint: $(STAMP)
	$(BIN)/ruff check ston_core service tests bench
	$(BIN)/ruff format --check ston_core service tests bench
	$(BIN)/mypy

format: $(STAMP)
	$(BIN)/ruff check --fix ston_core service tests bench
	$(BIN)/ruff format ston_core service tests bench

test: lint
	HYPOTHESIS_PROFILE=ci $(BIN)/python -m pytest -q

# The body-parser fuzz harness, far longer than its bounded run in the suite.
FUZZ_EXAMPLES ?= 20000
fuzz: $(STAMP)
	STON_FUZZ_EXAMPLES=$(FUZZ_EXAMPLES) $(BIN)/python -m pytest -q tests/service/test_fuzz.py

# Serve on $$PORT.  Runtime dependencies only, so a fresh machine needs no dev tools.
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	touch $(VENV)/.installed

serve: $(VENV)/.installed
	$(BIN)/python -m service --host $(HOST) --port $(PORT)

openapi: $(STAMP)
	$(BIN)/python -m service.openapi_doc

bench: $(STAMP)
	$(BIN)/python bench/bench_tighten.py
	$(BIN)/python bench/bench_hull.py
	$(BIN)/python bench/paper_experiments.py
	$(BIN)/python bench/bench_service.py

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
