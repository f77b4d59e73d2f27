# Two entry points do all set-up on a fresh machine: `make run` and `make test`.
PY      ?= python3.11
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
# Debian packages: what the service needs (the Dockerfile installs the same), and what only
# the tests need (headless Chromium for the browser tests; PostgreSQL's initdb + pg_ctl for the
# throwaway cluster of the PostgreSQL KB tests).
APT_PKGS := wordnet-base
APT_TEST_PKGS := chromium postgresql
# The web visualizer: npm packages (ui/package-lock.json) bundled into api/static/vendor/.
UI_DEPS   := ui/node_modules/.package-lock.json
UI_BUNDLE := api/static/vendor/robobrain-ui.js
# Neo4j's own Cypher checker (tests/test_cypher_portable.py lints every generated statement).
CYPHER_LINT := tests/cypher_lint/node_modules/.package-lock.json

.PHONY: setup system-deps run test lint bench mutation clean

setup: $(STAMP) $(UI_BUNDLE) $(CYPHER_LINT)

# Debian packages the project needs; installed only when missing.
system-deps:
	@missing=""; for p in $(APT_PKGS) $(APT_TEST_PKGS); do dpkg -s $$p >/dev/null 2>&1 || missing="$$missing $$p"; done; \
	if [ -n "$$missing" ]; then \
	  echo "installing Debian packages:$$missing"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq $$missing; \
	fi

$(STAMP): pyproject.toml | system-deps
	@command -v $(PY) >/dev/null || { echo "need $(PY)"; exit 1; }
	$(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[dev]'
	touch $(STAMP)

$(UI_DEPS): ui/package.json ui/package-lock.json
	@command -v npm >/dev/null || { echo "need Node.js 20 and npm (the visualizer's build)"; exit 1; }
	cd ui && npm ci --no-audit --no-fund --loglevel=error
	touch $(UI_DEPS)

$(CYPHER_LINT): tests/cypher_lint/package.json tests/cypher_lint/package-lock.json
	@command -v npm >/dev/null || { echo "need Node.js 20 and npm (Neo4j's Cypher checker)"; exit 1; }
	cd tests/cypher_lint && npm ci --no-audit --no-fund --loglevel=error
	touch $(CYPHER_LINT)

$(UI_BUNDLE): $(UI_DEPS) ui/build.mjs $(wildcard ui/src/*.js)
	cd ui && node build.mjs

run: setup system-deps
	$(BIN)/robobrain serve

test: setup system-deps
	$(BIN)/ruff check .
	$(BIN)/pytest -q

lint: setup
	$(BIN)/ruff check .

bench: setup system-deps
	$(BIN)/python bench/ingest_wordnet.py
	$(BIN)/python bench/load_bench.py

# Mutation testing of the core (mutmut 3, one module at a time with its fast tests; slow, so not
# part of `make test`): `make mutation`, or `make mutation MODULES=engine/belief.py`.
# Figures and the survivors judged equivalent: docs/mutation.md.
mutation: setup
	$(BIN)/python tools/mutation.py $(MODULES)

clean:
	rm -rf $(VENV) data .pytest_cache ui/node_modules api/static/vendor tests/cypher_lint/node_modules
