# Two commands do all the set-up on a fresh machine with Python 3.11 and pip:
#   make serve   -> creates .venv, installs the project, runs the service on 127.0.0.1:8000
#   make test    -> creates .venv, installs the project with dev tools and the bench extra (pyrvo),
#                   lints, type-checks, tests
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev,bench]'
	touch $(STAMP)

.PHONY: install serve test lint bench openapi
install: $(STAMP)

serve: $(STAMP)
	$(BIN)/formation serve

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy planner api sim bench formation_client

test: lint
	$(BIN)/pytest -q

bench: $(STAMP)
	$(BIN)/python -m bench.run --update-committed

openapi: $(STAMP)
	$(BIN)/python -m api.service.openapi
