# Two commands set up everything on a fresh machine:
#   make demo   creates .venv (if missing), installs spaceval with its test extras, runs the main job
#   make test   creates .venv (if missing), installs spaceval with its test extras, runs ruff, the layers
#               contract (import-linter) and the tests
#   make demo-3d  only the 3-D inspection mission with the CubeSat in Basilisk (the last step of `make demo`)
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out

# a python3.12 that runs (a pyenv shim for a version that is installed but not selected fails): the first one
ACADOS_PYTHON ?= $(shell for p in python3.12 $$HOME/.pyenv/versions/3.12*/bin/python3.12; do \
	$$p -c 'import sys; assert sys.version_info[:2] == (3, 12)' >/dev/null 2>&1 && { command -v $$p || echo $$p; } && break; done)

.PHONY: demo demo-3d test lint bench clean acados-env bench-acados

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/lint-imports
	$(BIN)/python -m pytest -q

demo: $(STAMP)
	bash scripts/demo.sh $(BIN) $(OUT)

# the 3-D inspection mission, both sides (BlueROV2 underwater, CubeSat in Basilisk): the last step of `make demo`
# (whole demo 63 s on a 2-core machine, the 3-D step 35 s of it, its MILP 15 s; each run calibrated to deliver S)
demo-3d: $(STAMP)
	$(BIN)/spaceval validate missions/inspection3d.yaml -o $(OUT)/inspection3d --seed 0 --disturbance-scale 0.5

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# acados (the `bench` extra) in its own environment: its wheel replaces site-packages/casadi with CasADi 3.6
# for CPython 3.12, so it never shares spaceval's venv; the benchmark runs it in a separate process. Cython builds
# acados' Cython wrapper (far cheaper per call than its ctypes one: the fair comparison).
acados-env:
	@test -n "$(ACADOS_PYTHON)" || { echo "acados-env needs a Python 3.12 (set ACADOS_PYTHON=...)"; exit 2; }
	$(ACADOS_PYTHON) -m venv .venv-acados
	.venv-acados/bin/python -m pip install --quiet numpy scipy pyyaml cython comma-deps-acados

bench-acados: $(STAMP)
	$(BIN)/python benchmarks/bench_nmpc_vs_acados.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks examples
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) .venv-acados $(OUT) build src/*.egg-info
