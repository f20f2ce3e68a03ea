# onorbit-cosim: the README's two commands are `make demo` and `make test`.
# Everything is installed into .venv by this file; nothing is needed beyond Python 3.11 + pip.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
FMUDIR := build/fmus
DEMO_SCENARIO ?= humanoid-visual-servoing
DEMO_OUT ?= results/demo

.PHONY: all setup fmus demo test test-fast lint book bench clean

all: test

$(STAMP): pyproject.toml setup.py
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

setup: $(STAMP)

# Orbit, perturbation and test FMUs (pythonfmu and C sources compiled with fmpy's helpers).
fmus: $(STAMP)
	$(BIN)/python fmus/build.py --out $(FMUDIR)

demo: fmus
	$(BIN)/onorbit-cosim run $(DEMO_SCENARIO) --out $(DEMO_OUT) --plot --overwrite
	$(BIN)/onorbit-cosim replay $(DEMO_OUT) --out $(DEMO_OUT)/replay.html

lint: $(STAMP)
	$(BIN)/ruff check .

test: fmus lint
	$(BIN)/python -m pytest -q -n 2 --dist worksteal --durations=25

# While iterating: skip the cases marked slow (CI and `make test` run everything).
test-fast: fmus
	$(BIN)/python -m pytest -q -n 2 --dist worksteal -m "not slow"

# The book, then read in headless Chromium with no network; screenshots: book/_build/screenshots.
book: fmus
	$(BIN)/onorbit-cosim book --check

# Basilisk (the optional extra `bench`) is the peer of benchmarks/bench_basilisk.py;
# valgrind (Debian's package, installed when missing and apt-get can) counts the
# instructions of benchmarks/bench_instructions.py, which says so and skips without it.
$(VENV)/.bench-stamp: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[test,bench]'
	command -v valgrind >/dev/null || (apt-get update -q && apt-get install -y -q valgrind) \
		|| echo "valgrind not installed: benchmarks/bench_instructions.py will skip"
	touch $@

bench: fmus $(VENV)/.bench-stamp
	$(BIN)/python benchmarks/run_all.py

clean:
	rm -rf build results book/_build .pytest_cache
