# Two commands do everything on a fresh machine: `make demo` and `make test`.
# Both create .venv when absent and install what they need.

PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
OUT ?= out/demo
export PYTHONUNBUFFERED := 1

.PHONY: demo test fuzz install lint clean

$(STAMP): setup.cfg pyproject.toml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# torch first: 2.13.0 is a CPU build on this machine's disk; the range in setup.cfg accepts it
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[train,dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(PY) -m studio.demo --out $(OUT)

lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/lint-imports

# Plain Qt widgets run offscreen; OpenGL views need a real X server (pytest-xvfb starts Xvfb).
test: lint
	QT_QPA_PLATFORM=offscreen $(PY) -m pytest -m "not gl" -p no:xvfb $(PYTEST_ARGS)
	QT_QPA_PLATFORM=xcb $(PY) -m pytest -m gl $(PYTEST_ARGS) || test $$? -eq 5

# Hostile-file fuzzing at length: 10k mutated files per reader, each case in a worker
# capped at 2 GB, with a CPU and a wall-clock limit; prints the counts per reader (~10+ minutes).
fuzz: $(STAMP)
	$(PY) -m tests.fuzz --cases 10000 --rss-mb 2048 --jobs 2

clean:
	rm -rf $(VENV) out runs .pytest_cache .ruff_cache
