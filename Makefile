# The two commands a new user runs: `make demo` and `make test`.
# Each creates the virtual environment in .venv and installs the project on first use.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed
export MUJOCO_GL ?= egl
export MESA_SHADER_CACHE_DISABLE ?= true
export MPLBACKEND ?= Agg

.PHONY: demo test bench install clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) scripts/plan_and_validate.py -o out

test: $(STAMP)
	$(PY) -m pytest -q

bench: $(STAMP)
	$(PY) scripts/bench_planner.py
	$(PY) scripts/bench.py

clean:
	rm -rf $(VENV) out
