# The two commands of the README: `make demo` (main job) and `make test`.
# Each creates .venv and installs the project on first use.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	# torch first, pinned: this machine holds the 2.13.0 CPU build; an open-ended torch pulls CUDA
	# (and vmas, which asks for any torch, then keeps this one).
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e ".[tests,tune,mpe,export,benchmark,ray,postgres,render,vmas]"
	touch $(STAMP)

demo: $(STAMP)
	$(BIN)/python -m sb3_br.demo

test: $(STAMP)
	$(BIN)/ruff check .
	# A PostgreSQL server for tests/test_postgres.py (apt, once); outside CI a failed install only skips that test.
	bash tests/scripts/ensure_postgres.sh
	# Two workers for two cores, one torch thread each: small networks run faster single-threaded.
	OMP_NUM_THREADS=1 $(BIN)/python -m pytest -q -n 2

lint: $(STAMP)
	$(BIN)/ruff check .

bench: $(STAMP)
	$(BIN)/python benchmarks/env_throughput.py
	$(BIN)/python benchmarks/train_throughput.py

clean:
	rm -rf $(VENV) .pytest_cache
