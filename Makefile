# navkit developer and user entry points. Everything installs into ./.venv.
PY      ?= python3
VENV    ?= .venv
BIN     := $(VENV)/bin
EPISODES ?= 1000
WORKERS ?=
EXECUTOR ?= local
ADDRESS ?=
SKIP    ?=
EXTRAS  ?= dev

.PHONY: install demo test test-all lint typecheck bench reports docs clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

install: $(BIN)/python
	$(BIN)/pip install -q -e ".[$(EXTRAS)]"

# The main job on an embedded default: a short comparison on generated scenes.
demo: install
	$(BIN)/navkit run --planner straight --scenario empty --seed 0 --plot demo.png
	$(BIN)/python -m navkit.demo

test: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/pytest -q -n 2 --dist loadgroup

test-all: install
	HYPOTHESIS_PROFILE=long $(BIN)/pytest -q -n 2 -m "slow or not slow"

lint: install
	$(BIN)/ruff check . && $(BIN)/ruff format --check .

typecheck: install
	$(BIN)/mypy

bench: install
	$(BIN)/python benchmarks/run_all.py

reports: install
	$(BIN)/python -m navkit.evaluation.reports --episodes $(EPISODES) --executor $(EXECUTOR) $(if $(ADDRESS),--address $(ADDRESS),) $(if $(WORKERS),--workers $(WORKERS),) $(if $(SKIP),--skip $(SKIP),)

# The documentation site (docs/, mkdocs.yml) into site/; strict: a warning (a broken link, a
# missing API reference) fails the build.
docs: $(BIN)/python
	$(BIN)/pip install -q -e ".[docs]"
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache *.egg-info
