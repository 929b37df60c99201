# Two entry points for a fresh machine: `make demo` and `make test`. Both create or refresh
# .venv from the pinned requirements, and skip the install when nothing changed. --no-compile:
# Python writes the bytecode of what it imports on first use, instead of pip compiling all of
# numpy, matplotlib and ROS up front (20 s instead of 39 s for a fresh .venv here).
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
PY := $(VENV)/bin/python
# Fast DDS 3.x reads FASTDDS_*, Jazzy's Fast DDS 2.14 reads only FASTRTPS_*: set both.
export FASTDDS_DEFAULT_PROFILES_FILE := $(CURDIR)/config/fastdds_localhost.xml
export FASTRTPS_DEFAULT_PROFILES_FILE := $(CURDIR)/config/fastdds_localhost.xml
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: demo test lint bench soak robustness study follow-study venv clean

venv: $(STAMP)

$(STAMP): requirements.txt setup.py package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check --no-compile -r requirements.txt
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

# make demo BASE=turtlebot3_burger runs that base profile (and its scenario_<BASE>_circle, if any).
demo: $(STAMP)
	$(PY) -m unicycle_abc_ros.ros.demo --record bags $(if $(BASE),--base $(BASE))

# Lint and format check (ruff.toml), the type check of the ROS-free core (setup.cfg [mypy]), then the suite.
lint: $(STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(PY) -m mypy unicycle_abc_ros/core

# The tests that touch no DDS on both cores (pytest-xdist), then those that do (marker `ros`, set on
# every test with a domain_id: test/harness/dds_guard.py) one at a time, so that no live loop's timing
# is measured beside another test's load. Plain `pytest` runs all of them serially.
test: lint
	UNICYCLE_ABC_NO_DDS=1 $(PY) -m pytest -n 2 -m 'not ros'
	$(PY) -m pytest -m ros

# make bench ONLY=loop (or ONLY="loop recorder"): re-measure those sections, keep the others in BENCHMARKS.md.
ONLY ?=
bench: $(STAMP)
	$(PY) -m unicycle_abc_ros.bench --out BENCHMARKS.md --notes unicycle_abc_ros/bench/notes.md $(if $(ONLY),--only $(ONLY))

# make soak MINUTES=60: the live loop for that long, RSS and CPU of each process, the recorder's loss report
# checked against the bag, the steady-state error; the figures go into RELIABILITY.md (section "Soak").
MINUTES ?= 60
soak: $(STAMP)
	$(PY) -m unicycle_abc_ros.bench.soak --minutes $(MINUTES) --out RELIABILITY.md

# The robustness study (README, "What will my base do to this controller?"): about a minute.
robustness: $(STAMP)
	$(PY) -m unicycle_abc_ros.cli.robustness --out docs/robustness --figure docs/figures/robustness.png

# The velocity-free tracking study (README, "Tracking without the reference's velocity"): about 20 s.
study: $(STAMP)
	$(PY) -m unicycle_abc_ros.cli.study --out docs/study --figure docs/figures/study.png

# The follow study (README, "Follow a leader"): about 15 s.
follow-study: $(STAMP)
	$(PY) -m unicycle_abc_ros.cli.study --follow --out docs/study --figure docs/figures/follow.png

clean:
	rm -rf $(VENV) build install log .pytest_cache .mypy_cache .ruff_cache
