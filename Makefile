# Two commands do all the set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
GENOME ?= genomes/sidewinder.json
SCENE ?= open

.PHONY: run test lint bench colcon clean

$(STAMP): requirements.txt setup.py setup.cfg package.xml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $@

# The main job: one trial of the shipped sidewinding genome, summary printed.
run: $(STAMP)
	$(VENV)/bin/evaluate --genome $(GENOME) --scene $(SCENE)

# The whole test suite (lint and type checks included).
test: $(STAMP)
	$(PY) -m pytest

lint: $(STAMP)
	$(VENV)/bin/ruff check snakebot_ros tests benchmarks
	$(PY) -m mypy snakebot_ros

bench: $(STAMP)
	$(PY) benchmarks/trial_speed.py

clean:
	rm -rf $(VENV) build install log *.egg-info
