# `make demo` and `make test` each create .venv if absent and install the project first.
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed

.PHONY: demo test lint install browser clean constraints reports docs

$(STAMP): pyproject.toml setup.py constraints.txt Makefile
	test -x $(PY) || python3 -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	# The CPU wheel of torch lies on disk; a looser requirement would pull a CUDA build.
	$(PY) -m pip install -q torch==2.13.0
	$(PY) -m pip install -q -c constraints.txt -e '.[dev]'
	touch $(STAMP)

install: $(STAMP)

# Pin what the environment has now (after an upgrade), for the next `make install`.
constraints: $(STAMP)
	{ sed -n '1,4p' constraints.txt; $(PY) -m pip freeze --exclude-editable | grep -v '^roughnav'; } > constraints.txt.new
	mv constraints.txt.new constraints.txt

demo: $(STAMP)
	$(VENV)/bin/roughnav study run smoke
	$(VENV)/bin/roughnav report smoke --out demo/smoke
	@echo "report: demo/smoke/index.html (figure demo/smoke/smoke-success.png)"

# Rebuild every committed report under reports/ from its data/ export, the index and the
# README's results table.
reports: $(STAMP)
	$(VENV)/bin/roughnav report --all --from reports --readme README.md

lint: $(STAMP)
	$(VENV)/bin/ruff check roughnav tests docs
	$(VENV)/bin/ruff format --check roughnav tests docs
	$(PY) tests/history_lint.py

# The docs site, built strictly: a broken link or a missing page fails.
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 DISABLE_MKDOCS_2_WARNING=true $(VENV)/bin/mkdocs build --strict --quiet

# The report's browser test opens a page in Debian's chromium: installed here when missing
# (apt-get as root, else sudo). Where there is no apt-get, the test is skipped with a note.
browser:
	@if command -v chromium >/dev/null 2>&1; then :; \
	elif command -v apt-get >/dev/null 2>&1; then \
	  echo "installing Debian's chromium for the report's browser test"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium >/dev/null; \
	else echo "note: no chromium and no apt-get: install Chromium for the browser test"; fi

test: lint docs browser
	ROUGHNAV_REQUIRE_BROWSER=$$(command -v apt-get >/dev/null 2>&1 && echo 1 || echo 0) \
	  $(VENV)/bin/python -m pytest -q -n auto --maxprocesses 4 --dist worksteal --durations 15

clean:
	rm -rf $(VENV) demo site .pytest_cache .ruff_cache
