# Two entry points for a fresh clone: `make quickstart` (train and evaluate) and `make test`.
# Both create .venv first. TORCH pins the torch wheel (from PyPI on Linux x86-64 that is a CUDA build;
# README has the CPU one); TORCH_PIP_ARGS passes extra pip arguments for it, e.g. an --index-url.
PYTHON ?= python3
VENV ?= .venv
TORCH ?= torch==2.13.0
TORCH_PIP_ARGS ?=
BIN := $(VENV)/bin

.PHONY: setup test quickstart lint bench

setup: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --disable-pip-version-check $(TORCH) $(TORCH_PIP_ARGS)
	$(BIN)/pip install --quiet --disable-pip-version-check -e '.[train,export,deploy,dev,postgres,dashboard]'
	touch $@

test: setup
	$(BIN)/pytest -n 2 --dist loadfile

lint: setup
	$(BIN)/ruff format --check . && $(BIN)/ruff check .

bench: setup
	$(BIN)/python benchmarks/bench_env.py

# The default recipe (stops at its validation goal), then the held-out evaluation beside the planners.
QUICKSTART_DIR ?= runs/quickstart
quickstart: setup
	$(BIN)/gh-harvest train --run-dir $(QUICKSTART_DIR)
	$(BIN)/gh-harvest evaluate --model $(QUICKSTART_DIR)/model.zip
