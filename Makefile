# offroad-sim: `make demo` runs the main job, `make test` runs lint and the tests.
# Both create .venv and install everything they need on first use.
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
export MUJOCO_GL ?= egl

.PHONY: demo test lint format bench render clean check-report

$(STAMP): pyproject.toml constraints.txt
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -c constraints.txt -e ".[dev]"
	touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/offroad-sim drive --scenario trail_easy --seed 0 --perception default --out out/demo

test: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PY) -m pytest -q -n 2 --dist loadfile

lint: $(STAMP)
	$(VENV)/bin/ruff check .

format: $(STAMP)
	$(VENV)/bin/ruff format .
	$(VENV)/bin/ruff check --fix .

# Opens a report in headless Chromium (installed by the check when missing): images load, no console
# errors, a screenshot of the first screen. REPORT=DIR picks another report folder.
REPORT ?= docs/campaign_default_rig
check-report: $(STAMP)
	$(PY) tools/check_report.py $(REPORT) --screenshot out/report_first_screen.png

bench: $(STAMP)
	$(VENV)/bin/offroad-sim bench --out out/bench.json

clean:
	rm -rf out .pytest_cache .ruff_cache
