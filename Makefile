# locomo — two commands on a fresh machine: `make demo` and `make test` (see README).
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
PIP    := $(VENV)/bin/pip
STAMP  := $(VENV)/.deps-stamp

.PHONY: demo test bench build clean

$(STAMP): requirements.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PIP) install -q --upgrade pip
	$(PIP) install -q -r requirements.txt
	touch $(STAMP)

# Editable install: rebuilding after editing one C++ file recompiles only that translation unit
# (scikit-build-core keeps build/ between runs). Same command: `make build`.
build: $(STAMP)
	mkdir -p build && flock build/.lock $(PIP) install -q --no-build-isolation --no-deps -e . -Ccmake.define.CMAKE_BUILD_TYPE=Release

demo: build
	$(PY) -m locomo.demo

test: build
	$(PY) -m pytest -q tests

bench: build
	$(PY) bench/run_all.py

clean:
	rm -rf build
