# Two commands do all the set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3.11
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
GENOME ?= genomes/sidewinder.json
SCENE ?= open
RUN_OUT ?= out/quick-$(shell date +%Y%m%d-%H%M%S)

.PHONY: run demo test test-fast lint bench clean ode-library screen

# The ODE engine (--engine ode) is built against the Open Dynamics Engine (Debian: libode-dev).
# As root with apt, a missing libode is installed here (as CI is); otherwise one line says what
# to install, and the package builds without the ODE engine.
ode-library:
	@if [ ! -f /usr/include/ode/ode.h ]; then \
	  if [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null; then \
	    echo 'installing libode-dev (the ODE engine)'; \
	    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq libode-dev \
	      >/dev/null; \
	  else \
	    echo 'note: --engine ode needs libode-dev (apt-get install libode-dev), then make again'; \
	  fi; \
	fi

$(STAMP): requirements.txt setup.py setup.cfg package.xml snakebot_ros/physics/_odesim.c \
		| ode-library
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	$(PY) -m pip install --quiet --no-deps --no-build-isolation -e .
	touch $@

# The main job: a short evolution (the quick preset, about a minute on 2 cores) in a new
# folder under out/, then its analysis (figures and a report) inside that folder; analyze
# prints the report's path last.
run: $(STAMP)
	$(VENV)/bin/evolver --preset quick --out $(RUN_OUT)
	$(VENV)/bin/analyze $(RUN_OUT) --out $(RUN_OUT)/analysis

# One trial of the shipped sidewinding genome, summary printed.
demo: $(STAMP)
	$(VENV)/bin/evaluate --genome $(GENOME) --scene $(SCENE)

# The whole test suite (lint and type checks included), one worker per CPU (pytest-xdist), a
# test module's tests on one worker (its fixtures, such as a ROS domain, made once).
TEST_WORKERS ?= auto
test: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile

# The edit loop: everything but the slow and the ROS tests (a few minutes); make test runs all.
test-fast: $(STAMP)
	$(PY) -m pytest -n $(TEST_WORKERS) --dist loadfile -m 'not slow and not ros'

lint: $(STAMP)
	$(VENV)/bin/ruff check snakebot_ros tests scripts benchmarks studies
	$(PY) -m mypy snakebot_ros

# The three speed benchmarks, one after the other: about BENCH_MINUTES minutes on two idle cores
# (longer beside other work). Each prints its figures on stdout and, on stderr, a line per
# measurement with the time left.
BENCH := trial_speed evolution_throughput ros_lockstep
BENCH_MINUTES := 4
bench: $(STAMP)
	@echo 'make bench: $(words $(BENCH)) benchmarks ($(BENCH)), about $(BENCH_MINUTES) min on two idle cores'
	@n=0; for name in $(BENCH); do n=$$((n + 1)); \
	  echo "make bench: [$$n/$(words $(BENCH))] benchmarks/$$name.py"; \
	  $(PY) benchmarks/$$name.py || exit $$?; done

# The screen of the paper's open readings: each reading one factor against the paper preset, on
# SCREEN_ENGINE (MuJoCo, where the paper preset does best: mean best 74.6 against 52.2 on ODE
# over seeds 0-4), SCREEN_RUNS runs of 100 x 20 with seeds 0...; every arm resumes where it stopped. Hours
# of CPU: run it in a frozen worktree, outputs under SCREEN_OUT. `make -j6 screen
# SCREEN_WORKERS=1` runs the arms side by side, so that they stay level when it is stopped.
SCREEN_ENGINE ?= mujoco
SCREEN_RUNS ?= 10
SCREEN_OUT ?= out/screen
SCREEN_WORKERS ?= 2
SCREEN_ARMS := faithful: time_steps:--time-unit=step mutation_per_node:--mutation-per=node \
	mating_pool:--selection=mating_pool generation_gap:--selection=generation_gap \
	incremental:--open-stage=6
screen: $(foreach arm,$(SCREEN_ARMS),screen-$(firstword $(subst :, ,$(arm))))
screen-%: $(STAMP)
	@option="$(patsubst $*:%,%,$(filter $*:%,$(SCREEN_ARMS)))"; out=$(SCREEN_OUT)/$*; \
	resume=; [ -f $$out/experiment.json ] && resume=--resume; \
	echo "screen arm $*: $${option:-the paper preset}"; \
	$(PY) -m snakebot_ros.cli.evolver --preset paper --engine $(SCREEN_ENGINE) --runs $(SCREEN_RUNS) \
	  --population 100 --generations 20 --workers $(SCREEN_WORKERS) $$option --out $$out $$resume

# The evidence of evolution experiments, made again from their folders (what analyze's evidence
# options write; see `analyze --help`). Paths are written as seen from the checkout, so that
# committed tables name them as a clone has them.
.PHONY: evidence example report
relative = $(foreach path,$(1),$(shell realpath -m --relative-to=$(CURDIR) $(path)))

# The first, small evidence of evolution: 4 runs of Table 1's operators at population 40, at
# most 12 generations, full 20 s trials in the corridor on PyBullet, 2 workers (10-15 minutes
# on 2 free cores), then the plot of best fitness per generation. An EVIDENCE_OUT that holds an
# experiment is continued (--resume), not replaced.
EVIDENCE_OUT ?= results/evolution/mid
evidence: $(STAMP)
	resume=; [ -f $(EVIDENCE_OUT)/experiment.json ] && resume=--resume; \
	$(VENV)/bin/evolver --preset paper --runs 4 --seed 0 --population 40 --generations 12 \
	  --workers 2 --engine pybullet --out $(EVIDENCE_OUT) $$resume
	$(PY) -m snakebot_ros.evolution.plot $(EVIDENCE_OUT) $(EVIDENCE_OUT)/best_fitness.png
	@echo "plot: $(EVIDENCE_OUT)/best_fitness.png"

# The committed example: what analyze makes of an experiment (EXAMPLE_FROM) and of its best
# genome, that genome's trial also recorded as a rosbag2 MCAP bag and analysed from the bag
# (into EXAMPLE_OUT/bag; the bag itself is not kept). About 20 s.
EXAMPLE_FROM ?= results/evolution/large
EXAMPLE_OUT ?= results/example
example: $(STAMP)
	$(VENV)/bin/analyze $(EXAMPLE_FROM) --out $(EXAMPLE_OUT)
	@best=$$($(PY) -c 'import json, sys; s = json.load(open(sys.argv[1])); \
	  print(next(r["genome"] for r in s["per_run"] if r["run"] == s["best"]["run"]))' \
	  $(EXAMPLE_OUT)/summary.json) && bag=$$(mktemp -d) && \
	echo "best genome: $$best" && \
	$(VENV)/bin/evaluate --genome $$best --record $$bag/best && \
	$(VENV)/bin/analyze $$bag/best --out $(EXAMPLE_OUT)/bag --no-render; \
	status=$$?; rm -rf $$bag; exit $$status

# The derived results of an evolution experiment, from its run folders:
#   make report EXPERIMENT=results/evolution/improved BASELINES="results/baselines/corridor_7844"
# the results table against the CMA-ES baselines (table.md, and the experiment's README.md
# between its <!-- table --> lines), the diagnostics (diagnostics.md) and the sensor ablation
# in each run's own worlds (ablation.md) of every finished run (one whose robust.json is
# written), then the analysis of every run folder, finished or under way (analysis/: the
# convergence figure, the paper's Fig. 5, and the strategy table). A few minutes on 2 cores.
EXPERIMENT ?=
BASELINES ?=
REPORT_DIR = $(call relative,$(EXPERIMENT))
report: $(STAMP)
	@if [ -z "$(EXPERIMENT)" ] || [ ! -d "$(EXPERIMENT)" ]; then \
	  echo 'make report: give EXPERIMENT=DIR, an experiment folder (and BASELINES="DIR ...")' \
	    >&2; exit 2; fi
	$(VENV)/bin/analyze --table $(REPORT_DIR) \
	  $(foreach baseline,$(call relative,$(BASELINES)),--baseline $(baseline))
	@if ls $(EXPERIMENT)/run_*/robust.json >/dev/null 2>&1; then \
	  set -x; $(VENV)/bin/analyze --diagnose $(REPORT_DIR) >/dev/null && \
	  $(VENV)/bin/analyze --ablation $(REPORT_DIR) --workers 2 >/dev/null; \
	else echo 'make report: no run has finished yet: no diagnostics or ablation'; fi
	$(VENV)/bin/analyze $(REPORT_DIR) --out $(REPORT_DIR)/analysis --no-render >/dev/null
	@echo 'report: $(REPORT_DIR)/table.md $(REPORT_DIR)/diagnostics.md' \
	  '$(REPORT_DIR)/ablation.md $(REPORT_DIR)/analysis/report.md'

clean:
	rm -rf $(VENV) build install log *.egg-info
