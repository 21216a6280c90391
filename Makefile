# One entry point for set-up, tests and the server, locally and in CI.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
TEST_STAMP := $(VENV)/.installed-test
# What Vantage needs to run (make setup, make serve), and that with the test and the
# distributed (Ray) extras (make test), each pinned with the hashes of its files. The
# runtime lock is resolved within the full one, so the two pin the same versions.
LOCK := requirements.lock
TEST_LOCK := requirements-test.lock
# The locks' resolver, in a venv of its own so it is not part of the locked set.
UV_VERSION := 0.13.15
LOCK_TOOLS := $(VENV)/lock-tools
UV_COMPILE = $(LOCK_TOOLS)/bin/uv pip compile pyproject.toml --universal --python-version 3.11 \
	--generate-hashes --custom-compile-command 'make lock' --quiet

.PHONY: setup setup-test lock test lint serve bench clean

setup: $(STAMP)

setup-test: $(TEST_STAMP)

# The pinned set, then Vantage itself without dependencies: the lock alone says what is
# installed, and pip check fails when pyproject.toml needs a package the lock lacks (run
# make lock). Runs again only when pyproject.toml or the lock changes (`make clean setup`
# also drops packages the lock no longer names). --no-compile: Python byte-compiles a
# module when it is first imported, not all 537 MB at install (a bare setup 41 s -> 33 s).
$(STAMP): pyproject.toml $(LOCK)
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --no-compile --require-hashes -r $(LOCK)
	$(BIN)/pip install --quiet --no-deps -e .
	$(BIN)/pip check
	touch $(STAMP)

# The test and Ray packages on top (the runtime's pins are the same in both locks).
$(TEST_STAMP): $(STAMP) $(TEST_LOCK)
	$(BIN)/pip install --quiet --no-compile --require-hashes -r $(TEST_LOCK)
	$(BIN)/pip check
	touch $(TEST_STAMP)

# Re-resolve both locks from pyproject.toml, keeping the pins that still fit; for the
# newest releases: make lock LOCK_FLAGS=--upgrade
lock:
	test -x $(LOCK_TOOLS)/bin/uv || { $(PYTHON) -m venv $(LOCK_TOOLS) && \
		$(LOCK_TOOLS)/bin/pip install --quiet uv==$(UV_VERSION); }
	$(UV_COMPILE) --extra test --extra distributed $(LOCK_FLAGS) -o $(TEST_LOCK)
	$(UV_COMPILE) --constraint $(TEST_LOCK) -o $(LOCK)

lint: setup-test
	$(BIN)/ruff check server tests
	$(BIN)/ruff format --check server tests

# The suite on TEST_WORKERS pytest-xdist workers, each test file on one worker (its module's
# server and database start once); TEST_WORKERS=0 runs it in this process, one test at a time.
# Three on two cores: the live tests spend much of their time waiting on servers and robots.
TEST_WORKERS ?= 3

test: setup-test
	$(BIN)/ruff check server tests
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadfile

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
