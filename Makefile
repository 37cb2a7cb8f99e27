# structcolor: the two commands that matter are `make demo` and `make test`.
# Both create .venv (Python 3.13, pinned requirements.txt) when it is missing.

SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
FILE ?=

# Python 3.13 (bpy 5.3.0 needs it): PATH first, then pyenv's install, then the usual prefixes.
PYTHON313 ?= $(shell for p in python3.13 $$HOME/.pyenv/versions/3.13*/bin/python3.13 /root/.pyenv/versions/3.13*/bin/python3.13 /usr/local/bin/python3.13 /usr/bin/python3.13; do \
	  if command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; sys.exit(sys.version_info[:2] != (3, 13))' 2>/dev/null; then command -v $$p; break; fi; done)

.PHONY: venv demo test test-fast bench bench-quick fuzz extension clean

$(PY): requirements.txt
	@if [ -z "$(PYTHON313)" ]; then \
	  echo "structcolor: Python 3.13 not found (bpy 5.3.0 needs it). Install it, e.g. 'pyenv install 3.13.0', or run make PYTHON313=/path/to/python3.13" >&2; exit 2; fi
	@echo "Creating $(VENV) with $(PYTHON313)"
	$(PYTHON313) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	@touch $(PY)

venv: $(PY)

demo: $(PY)
	./structcolor demo -o out $(FILE)

test: $(PY)
	$(PY) -m pytest -q tests

test-fast: $(PY)
	$(PY) -m pytest -q tests -m "not slow"

bench: $(PY)
	$(PY) bench/run.py

bench-quick: $(PY)
	$(PY) bench/run.py --quick

# The long seeded mutation fuzz of every real file (tests/test_fuzz.py runs a sample).
fuzz: $(PY)
	$(PY) bench/fuzz.py --out bench/results/fuzz.json

extension: $(PY)
	$(PY) build_extension.py

clean:
	rm -rf out dist build .pytest_cache
