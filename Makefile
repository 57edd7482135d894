# The two commands of the README. Each creates and fills .venv when it is missing.
#
# The package builds its native core (src/, CMakeLists.txt) when it is installed; the stamp
# depends on the C++ sources, so `make test` rebuilds the extension after a change (incrementally:
# the build folder build/ persists, one translation unit per concept). The build requirements of
# pyproject.toml go into .venv and the editable install runs without build isolation, so that the
# extension is built against the very pin wheel it runs with.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
NATIVE_SOURCES := CMakeLists.txt $(wildcard src/*.hpp src/*.cpp)

.PHONY: reproduce test lint bench clean-venv clean-native

$(STAMP): pyproject.toml $(NATIVE_SOURCES)
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -c "import subprocess, sys, tomllib; \
	req = tomllib.load(open('pyproject.toml', 'rb'))['build-system']['requires']; \
	sys.exit(subprocess.call([sys.executable, '-m', 'pip', 'install', '--quiet', *req]))"
	command -v cmake >/dev/null 2>&1 || $(BIN)/python -m pip install --quiet 'cmake>=3.18' ninja
	$(BIN)/python -m pip install --quiet --no-build-isolation -e '.[dev]'
	touch $(STAMP)

reproduce: $(STAMP)
	$(BIN)/bracing reproduce --out results

test: $(STAMP)
	$(BIN)/python -m pytest -n auto

lint: $(STAMP)
	$(BIN)/ruff check bracing tests benchmarks tools
	$(BIN)/mypy

bench: $(STAMP)
	$(BIN)/python benchmarks/bench_simulate.py

clean-venv:
	rm -rf $(VENV)

clean-native:
	rm -rf build
