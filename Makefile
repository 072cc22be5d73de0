# Two entry points, both self-contained on a machine with Python 3.11 and make:
#   make demo   fair the bundled sample and write STEP, report, plots and HTML to demo-out/
#   make test   the sample-case regression check, then the test suite
PYTHON ?= python3.11
VENV   ?= .venv
PY      = $(VENV)/bin/python
STAMP   = $(VENV)/.installed

.PHONY: demo test venv bench clean

venv: $(STAMP)

$(STAMP): pyproject.toml constraints.txt
	@command -v $(PYTHON) >/dev/null 2>&1 || { echo "error: $(PYTHON) not found (set PYTHON=...)" >&2; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e ".[dev,dask]"
	@touch $(STAMP)

demo: $(STAMP)
	$(PY) -m wireframe_fair.demo demo-out

test: $(STAMP)
	@$(VENV)/bin/wireframe-fair check cases/; c=$$?; \
	$(PY) -m pytest -n 2 -q tests; p=$$?; \
	test $$c -eq 0 -a $$p -eq 0

bench: $(STAMP)
	for b in benchmarks/bench_*.py; do $(PY) $$b --write || exit 1; done

clean:
	rm -rf $(VENV) demo-out .pytest_cache
