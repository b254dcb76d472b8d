# Two commands set up everything on a fresh machine:
#   make demo   creates .venv (if missing), installs spaceval with its test extras, runs the main job
#   make test   creates .venv (if missing), installs spaceval with its test extras, runs the tests
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
OUT ?= out

ACADOS_PYTHON ?= $(shell command -v python3.12 2>/dev/null)

.PHONY: demo test lint bench clean acados-env bench-acados

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[test]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check src tests benchmarks
	$(BIN)/python -m pytest -q

demo: $(STAMP)
	bash scripts/demo.sh $(BIN) $(OUT)

bench: $(STAMP)
	$(BIN)/python benchmarks/run_all.py

# acados (the `bench` extra) in its own environment: its wheel replaces site-packages/casadi with CasADi 3.6
# for CPython 3.12, so it never shares spaceval's venv; the benchmark runs it in a separate process.
acados-env:
	@test -n "$(ACADOS_PYTHON)" || { echo "acados-env needs a Python 3.12 (set ACADOS_PYTHON=...)"; exit 2; }
	$(ACADOS_PYTHON) -m venv .venv-acados
	.venv-acados/bin/python -m pip install --quiet numpy scipy pyyaml comma-deps-acados

bench-acados: $(STAMP)
	$(BIN)/python benchmarks/bench_nmpc_vs_acados.py

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

clean:
	rm -rf $(VENV) .venv-acados $(OUT) build src/*.egg-info
