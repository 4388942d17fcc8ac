# Set-up and everyday commands. `make demo` and `make test` work on a fresh machine.
VENV ?= .venv
# python3.12 when it runs here (a pyenv shim may exist without the version), else python3.
PYTHON ?= $(shell for p in python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12 python3; do \
	command -v $$p >/dev/null 2>&1 && $$p -c 'import sys; assert sys.version_info >= (3, 10)' >/dev/null 2>&1 && { echo $$p; break; }; done)
BIN := $(VENV)/bin

.PHONY: setup demo test lint bench bench-quick clean reach-map

# Exact versions the suite passes with; pyproject.toml keeps the ranges for `pip install -e .`.
PIP_INSTALL = $(BIN)/pip install --quiet -c constraints.txt
# The compiled kernels: built once, next to their sources (see drake_tt/core/compiled.py).
KERNELS := drake_tt/core/_flight_aot.sources.json drake_tt/robot/_reach_aot.sources.json \
	drake_tt/planning/_shooting_aot.sources.json

# The package and what it needs to run (the demo); setuptools builds the compiled kernels.
$(BIN)/drake-tt: pyproject.toml constraints.txt
	@test -n "$(PYTHON)" || { echo "no Python >= 3.10 found (tried python3.12, python3)"; exit 1; }
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@echo "installing drake_tt and its dependencies into $(VENV) (about a minute) ..."
	$(BIN)/pip install --quiet --upgrade pip
	$(PIP_INSTALL) -e . setuptools
	@touch $@

# The test extras (pytest, ruff, Ray, CasADi, ...), for `make test` only.
$(VENV)/.test-extras: $(BIN)/drake-tt
	@echo "installing the test extras into $(VENV) ..."
	$(PIP_INSTALL) -e '.[test]'
	@touch $@

$(KERNELS) &: $(BIN)/drake-tt drake_tt/core/flight_kernels.py drake_tt/robot/reach.py \
		drake_tt/planning/shooting_kernels.py drake_tt/core/compiled.py
	$(BIN)/python -m drake_tt.planning.compile_kernels

setup: $(BIN)/drake-tt $(KERNELS)

demo: setup
	$(BIN)/drake-tt demo --out out/demo

test: setup $(VENV)/.test-extras
	$(BIN)/python -m pytest -q

lint: setup $(VENV)/.test-extras
	$(BIN)/ruff check drake_tt tests benchmarks examples
	$(BIN)/ruff format --check drake_tt tests benchmarks examples

bench: setup $(VENV)/.test-extras
	$(BIN)/python -m benchmarks.simulate
	$(BIN)/python -m benchmarks.run
	$(BIN)/python -m benchmarks.plots
	$(BIN)/python -m benchmarks.player
	$(BIN)/python -m benchmarks.racket_models
	$(BIN)/python -m benchmarks.reality_gap

clean:
	rm -rf $(VENV) .pytest_cache .hypothesis

bench-quick: setup $(VENV)/.test-extras
	$(BIN)/python -m benchmarks.run --quick

# The arm's reachability map (models/kr6_arm_reach.npz), by inverse kinematics (~3.5 min).
reach-map: setup
	$(BIN)/python -m drake_tt.robot.reach_build --cell kr6 --out models/kr6_arm_reach.npz
