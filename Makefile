# `make demo` and `make test` work on a fresh clone: they create .venv and install
# the exact versions in requirements.lock first.
PYTHON ?= python3.11
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp

.PHONY: demo test suite test-slow test-browser browser lint typecheck bench clean

$(STAMP): requirements.lock pyproject.toml
	@command -v $(PYTHON) >/dev/null || { echo "error: $(PYTHON) not found; forcealign needs Python 3.11 (set PYTHON=...)"; exit 2; }
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip
	$(PY) -m pip install -q -r requirements.lock
	$(PY) -m pip install -q --no-deps --no-build-isolation -e .
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/forcealign reproduce --scale demo --out out/demo

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks

# mypy on src/ (pyproject.toml [tool.mypy]): interfaces and Literal sets are checked, not just written.
typecheck: $(STAMP)
	$(VENV)/bin/mypy

# mypy and the suite run side by side (together they keep both cores of a small machine busy);
# make fails if either does.
test: lint
	@$(MAKE) --no-print-directory -j2 typecheck suite

# The default suite on every core (pytest-xdist), a test file per worker so module fixtures are built once.
suite: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile

test-slow: $(STAMP)
	$(PY) -m pytest -q -n auto --dist loadfile -m "slow and not browser"

# Headless Chromium and its WebDriver from the OS packages (Debian: chromium, chromium-driver),
# for the report's browser test. Installs only what is missing; needs root or sudo.
browser:
	@command -v chromium >/dev/null && command -v chromedriver >/dev/null || { \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -q && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -q chromium chromium-driver; }

# Opens a reproduction's report.html in the browser (FORCEALIGN_REPORT=path/report.html, default
# out/demo/report.html from `make demo`; without one the test builds a micro reproduction first).
test-browser: $(STAMP) browser
	$(PY) -m pytest -q -m browser tests/test_report_browser.py

bench: $(STAMP)
	$(PY) benchmarks/probe_cost.py
	$(PY) benchmarks/scan_cost.py

clean:
	rm -rf $(VENV) out build src/*.egg-info
