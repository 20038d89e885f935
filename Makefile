# rworld: `make run` starts the service, `make test` runs every test.
# Both create .venv when it is missing and install what they need into it.

PYTHON ?= python3
VENV   ?= .venv
BIN     = $(VENV)/bin
HOST   ?= 127.0.0.1
PORT   ?= 8000
DB     ?= sqlite:///rworld.db

.PHONY: run test bench lint format clean install browser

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

# The viewer test drives Debian's chromium (Playwright downloads no browser here).
browser:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the viewer test"; \
	  (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium) \
	  || echo "could not install chromium: set RWORLD_SKIP_BROWSER=1 to skip the viewer test"; }

test: $(VENV)/.installed-dev browser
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
