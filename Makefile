# The two commands of the README. Each creates .venv when it is missing and installs
# what it needs, so that a fresh machine with Python >= 3.11 needs nothing else.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
OUT ?= out

.PHONY: test reproduce bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(VENV)/.installed-test: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e ".[test]"
	touch $@

# reproduce's install also compiles its kernels ahead (famsim warmup, one process per core)
$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/python -m pip install --quiet -e .
	$(BIN)/famsim warmup
	touch $@

# the linter and the formatter first (seconds), then the suite
LINTED := src tests tools benchmarks

test: $(VENV)/.installed-test
	$(BIN)/ruff check $(LINTED)
	$(BIN)/ruff format --check $(LINTED)
	$(BIN)/python -m pytest

reproduce: $(VENV)/.installed
	$(BIN)/famsim reproduce --out $(OUT)

# speed benchmarks (a few minutes): open loop against scipy, closed loop against python-control,
# the closed loop against a plain C reference of the same model (built with the system's cc)
# (a benchmark-only dependency, pinned here). BENCH_ARGS go to both scripts (e.g.
# BENCH_ARGS=--update-readme); OPEN_LOOP_ARGS, CLOSED_LOOP_ARGS and SWEEP_ARGS to one each.
bench: $(VENV)/.installed-test
	$(BIN)/python -m pip install --quiet control==0.10.2
	$(BIN)/python benchmarks/bench_open_loop.py $(BENCH_ARGS) $(OPEN_LOOP_ARGS)
	$(BIN)/python benchmarks/bench_closed_loop.py $(BENCH_ARGS) $(CLOSED_LOOP_ARGS)
	$(BIN)/python benchmarks/bench_sweep.py $(BENCH_ARGS) $(SWEEP_ARGS)
	$(BIN)/python benchmarks/bench_c_reference.py $(BENCH_ARGS)

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache
