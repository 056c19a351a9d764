# terranav: two commands on a fresh machine: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast bench clean venv

venv: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e ".[dev]"
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/terranav demo --out terranav-demo

# the suite in parallel, one worker per core (pytest-xdist); a test file stays on one worker so that
# its module fixtures (the real-data runs) are computed once
test: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile

test-fast: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile -m "not slow"

bench: $(STAMP)
	$(PY) benchmarks/bench_ins.py

clean:
	rm -rf $(VENV) terranav-demo .pytest_cache
