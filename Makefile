# Two commands do all the set-up on a fresh machine with Python 3.11 and pip:
#   make serve   -> creates .venv, installs the locked dependencies and the project, runs the
#                   service on 127.0.0.1:8000
#   make test    -> the same .venv (dev tools, the bench extra pyrvo and the flight extra rotorpy
#                   included), then lints, type-checks and runs the tests
# Every dependency, dev tools and build backend included, is pinned with hashes in
# requirements.lock; `make lock` refreshes it on purpose (then commit it).
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements.lock

$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --require-hashes --no-deps -r $(LOCK)
	$(BIN)/pip install --quiet --no-deps --no-build-isolation -e .
	$(BIN)/pip check
	touch $(STAMP)

.PHONY: install serve test test-fast slow-list lint lock bench openapi
install: $(STAMP)

serve: $(STAMP)
	$(BIN)/formation serve

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy planner api sim bench formation_client

test: lint
	$(BIN)/pytest -q

# The quick loop: lint, types and the tests that take under a second each (tests/slow_tests.txt
# lists the others; tests/conftest.py marks them slow). `make slow-list` rewrites that list from
# a run of the whole suite.
test-fast: lint
	$(BIN)/pytest -q -m "not slow"

slow-list: $(STAMP)
	$(BIN)/pytest -q --write-slow-list

# Re-resolve every dependency to its newest allowed release (python 3.11, all platforms), with
# hashes; setuptools and wheel are locked too, for the editable install without build isolation.
# uv itself comes at the version the lock pins, so a changed pyproject.toml can still be locked.
lock:
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --no-deps "$$(grep -oE '^uv==[^ ]+' $(LOCK))"
	printf 'setuptools>=68\nwheel\n' | $(BIN)/uv pip compile pyproject.toml - \
	  --extra dev --extra bench --extra flight --python-version 3.11 --universal \
	  --generate-hashes --custom-compile-command "make lock" -o $(LOCK)

bench: $(STAMP)
	$(BIN)/python -m bench.run --update-committed

openapi: $(STAMP)
	$(BIN)/python -m api.service.openapi
