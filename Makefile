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

# The engine and camera benchmarks of docs/benchmarks.md, one JSON line each.
bench: setup
	$(BIN)/vantage bench reward --map small_house --start 0.33,-0.27 \
		--known-radius 6 --stride 1 --beams 360 --json
	$(BIN)/vantage bench kernel --json
	$(BIN)/vantage bench incremental --json
	$(BIN)/vantage bench planner --json
	$(BIN)/vantage bench stitch --json

clean:
	rm -rf $(VENV) .pytest_cache
