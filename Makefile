# `make demo` and `make test` each create .venv if absent and install the project first.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint install clean

$(STAMP): pyproject.toml Makefile
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# The CPU wheel of torch lies on disk; a looser requirement would pull a CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/roughnav study run smoke
	$(VENV)/bin/roughnav report smoke --out reports/smoke
	@echo "report: reports/smoke/index.html (figure reports/smoke/smoke-success.png)"

lint: $(STAMP)
	$(VENV)/bin/ruff check roughnav tests
	$(VENV)/bin/ruff format --check roughnav tests

test: lint
	$(VENV)/bin/python -m pytest -q

clean:
	rm -rf $(VENV) demo .pytest_cache .ruff_cache
