# One entry point for set-up, tests and the server, locally and in CI.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup test lint serve bench clean

setup: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[test]'
	touch $(STAMP)

lint: setup
	$(BIN)/ruff check server tests
	$(BIN)/ruff format --check server tests

test: setup
	$(BIN)/ruff check server tests
	$(BIN)/python -m pytest -q

serve: setup
	$(BIN)/vantage serve

bench: setup
	$(BIN)/vantage bench all

clean:
	rm -rf $(VENV) .pytest_cache
