# rworld: `make run` starts the service, `make test` runs every test.
# Both create .venv when it is missing and install what they need into it.

PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
HOST   ?= 127.0.0.1
PORT   ?= 8000
DB     ?= sqlite:///rworld.db

.PHONY: run test bench lint format clean install

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed-%: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[$*]"
	touch $@

install: $(VENV)/.installed-dev

run: $(VENV)/.installed-dev
	@echo "rworld: starting on http://$(HOST):$(PORT) — API docs at http://$(HOST):$(PORT)/docs"
	$(BIN)/rworld serve --host $(HOST) --port $(PORT) --db $(DB)

test: $(VENV)/.installed-dev
	$(BIN)/python -m pytest $(PYTEST_ARGS)

bench: $(VENV)/.installed-dev $(VENV)/.installed-bench
	$(BIN)/python -m bench.run $(BENCH)

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check rworld api migrations tests bench
	$(BIN)/ruff format --check rworld api migrations tests bench
	$(BIN)/mypy

format: $(VENV)/.installed-dev
	$(BIN)/ruff format rworld api migrations tests bench
	$(BIN)/ruff check --fix rworld api migrations tests bench

clean:
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache .hypothesis
