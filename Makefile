# The two commands of the README: `make demo` (main job) and `make test`.
# Each creates .venv and installs the project on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# Bytecode is written on first import even where the shell sets PYTHONDONTWRITEBYTECODE (this machine
# does): the install writes none (--no-compile below), so without this every Python process of the tests
# compiled torch, SB3 and the project from source again, about 9 s of a 13 s import (measured with 2 runs
# beside it; 4 s once the bytecode is there), and the tests start dozens of processes.
unexport PYTHONDONTWRITEBYTECODE

.PHONY: demo test test-slow docs lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first, pinned: this machine holds the 2.13.0 CPU build; an open-ended torch pulls CUDA
	# (and vmas, which asks for any torch, then keeps this one).
	$(BIN)/python -m pip install -q --no-compile torch==2.13.0
	# --no-compile: no bytecode for the ~40k files of the extras (ray, sphinx, ...) at install time;
	# Python compiles only what is imported, on first import (a fresh install: 143 s instead of 308 s).
	$(BIN)/python -m pip install -q --no-compile -e ".[tests,tune,mpe,export,benchmark,ray,postgres,render,vmas,docs]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m sb3_br.demo

test: $(STAMP)
	$(BIN)/ruff check .
	# The documentation site, warnings as errors: a broken link or reference fails the tests.
	$(MAKE) docs
	# A PostgreSQL server for tests/test_postgres.py (apt, once); outside CI a failed install only skips that test.
	bash tests/scripts/ensure_postgres.sh
	# Two workers for two cores, one torch thread each: small networks run faster single-threaded.
	# The tests marked slow (learning runs, local Ray clusters, worker-process equality runs: each well
	# over 20 s here) are `make test-slow`; with them the suite passes 15 minutes on 2 cores.
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 2 --dist worksteal -m "not slow" --durations=25

# The slow tests alone (about 15 minutes on 2 cores): each algorithm beats a random team, the Ray
# backends, process learners bit for bit, the reproduce grid, concurrent tuning workers.
test-slow: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 2 --dist worksteal -m slow

# The Sphinx site (docs/: Markdown pages through myst, the API from the docstrings) into docs/_build/html.
docs: $(STAMP)
	OMP_NUM_THREADS=1 $(BIN)/python -m sphinx -W --keep-going -q -b html docs docs/_build/html

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py
	$(BIN)/python benchmarks/train_throughput.py

clean:
	rm -rf $(VENV) .pytest_cache docs/_build
