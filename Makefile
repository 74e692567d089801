# Two commands set up a fresh machine: `make demo` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin

$(BIN)/declutter: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e ".[dev]"
	touch $@

.PHONY: demo test lint
demo: $(BIN)/declutter
	$(BIN)/declutter demo --out runs/demo

test: $(BIN)/declutter
	$(BIN)/python -m pytest -q

lint: $(BIN)/declutter
	$(BIN)/ruff check src tests tools && $(BIN)/ruff format --check src tests tools
