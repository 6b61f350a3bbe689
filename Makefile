# kinrel — two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed

.PHONY: demo test test-fast lint docs venv bench clean

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install -q -e ".[test,lint,plot,docs,fleet]"
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(PY) -m kinrel.cli.demo

test: $(STAMP)
	$(PY) -m pytest -q -n 2

test-fast: $(STAMP)
	$(PY) -m pytest -q -n 2 -m "not slow"

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/mypy

# the API reference from the docstrings (numpydoc), public API of each sub-package; any warning fails
API_MODULES = kinrel kinrel.geometry kinrel.uncertainty kinrel.domains kinrel.reliability \
              kinrel.reliability.analytic kinrel.reliability.montecarlo kinrel.workspace \
              kinrel.measurement kinrel.lifetime kinrel.study kinrel.report kinrel.fleet
docs: $(STAMP)
	rm -rf build/docs
	$(PY) -W error -m pdoc -d numpy --math --no-show-source -o build/docs $(API_MODULES)
	@echo "API reference: build/docs/index.html"

bench: $(STAMP)
	for f in benchmarks/bench_*.py; do $(PY) $$f || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info src/*.egg-info
