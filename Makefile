# Two commands on a fresh machine (only Python 3.11+ and pip needed):
#   make paper   sets up .venv and reproduces the paper's section 6 into results/paper
#   make test    sets up .venv and runs the test suite
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[test]"
	touch $@

.PHONY: paper test bench clean
paper: $(VENV)/.installed
	$(VENV)/bin/flexjoint paper --out results/paper

test: $(VENV)/.installed
	$(PY) -m pytest -n auto --maxprocesses 4

bench: $(VENV)/.installed     # the quick benchmark into results/bench; --write-docs rewrites docs/performance.md
	$(PY) -m pip install --quiet -e ".[bench]"
	$(PY) benchmarks/run.py --quick

clean:
	rm -rf $(VENV) results build *.egg-info
