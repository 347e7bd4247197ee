# Quick start: `make demo` runs the toolkit end to end, `make test` runs the test suite.
# Both create (or reuse) the virtual environment .venv in this checkout and install ballmill into it.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed

.PHONY: demo test test-slow bench install

install: $(STAMP)

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade pip
	$(VENV)/bin/python -m pip install -q -e ".[test]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/ballmill demo

test: $(STAMP)
	$(VENV)/bin/python -m pytest -n 2

test-slow: $(STAMP)
	$(VENV)/bin/python -m pytest -m slow

bench: $(STAMP)
	$(VENV)/bin/python -m pip install -q -e ".[test,bench]"
	$(VENV)/bin/python benchmarks/run_all.py
