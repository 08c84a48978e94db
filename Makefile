# The two commands a new user runs: `make demo` and `make test`.
# Each creates the virtual environment in .venv and installs the project on first use.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
export MUJOCO_GL ?= egl
export MESA_SHADER_CACHE_DISABLE ?= true
export MPLBACKEND ?= Agg

.PHONY: demo test test-long docs lint bench install clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test,docs,lint,cluster]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) scripts/plan_and_validate.py -o out

# PYTHONDONTWRITEBYTECODE= : Python's own bytecode caches (__pycache__, ignored by git), which some
# environments turn off: with them pytest does not rewrite and compile the test modules again in each of
# its workers at every run (about 2.5 s of each worker's start)
test: $(STAMP)
	PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -q

# the long tests, deselected by `make test`: the 30 s walks on command of Talos and the G1 (minutes each), a G1
# push and a Talos push replanned in the loop (two 6 s replays each) and the whole-process ones (Ray instances, signals to a process
# group, a pip install); CI runs them
test-long: $(STAMP)
	PYTHONDONTWRITEBYTECODE= $(PY) -m pytest -q -m long

docs: $(STAMP)
	$(VENV)/bin/sphinx-build -E -q -W --keep-going -b html docs/api docs/_build/html
	@echo "API reference: docs/_build/html/index.html"

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(PY) scripts/lint_layers.py  # lint-imports: the layer contract of pyproject.toml

bench: $(STAMP)
	$(PY) scripts/bench_planner.py
	$(PY) scripts/bench.py

clean:
	rm -rf $(VENV) out docs/_build
