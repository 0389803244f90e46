# Quick start: `make demo` and `make test` both build .venv on first use.
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed
OUT ?= out

.PHONY: demo test bench toss gestures fleets reliability clean setup

setup: $(STAMP)

# Reinstall whenever the package's build changes; the editable install also compiles the optional
# C physics step (setup.py) into sitl/, or warns and leaves the pure-Python step if it cannot.
$(STAMP): pyproject.toml setup.py sitl/_quadrotor_step.c
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install --quiet --upgrade pip
	$(VENV)/bin/python -m pip install --quiet -e '.[dev]'
	touch $(STAMP)

# The main job: a mission flown over MAVLink by separate sitl / companion / gcs processes,
# then the thesis's circle (3.49) in-process, each with a summary and a plot.
demo: $(STAMP)
	$(VENV)/bin/quatstack demo --out $(OUT)/demo
	$(VENV)/bin/quatstack run missions/scenarios/thesis_circle.toml \
	    --plot $(OUT)/thesis_circle.png --json $(OUT)/thesis_circle.json --csv $(OUT)/thesis_circle.csv

# One worker per CPU (pytest-xdist), each file on one worker: its module fixtures start once, and
# the suite's many waits on processes and sockets overlap (10 min on 2 CPUs, against 25 serially).
test: $(STAMP)
	$(VENV)/bin/python -m pytest -n auto --dist loadfile

bench: $(STAMP)
	$(VENV)/bin/python bench/sim_speed.py

# The hand-toss campaign of docs/TOSS.md (4 airframes x thesis/baseline x TRIALS throws): rewrites its
# tables and docs/toss/*.png; rows in $(OUT)/toss. Needs the simulated hand and the THROW mode.
TRIALS ?= 1000
toss: $(STAMP)
	$(VENV)/bin/python bench/toss_feasibility.py --n 10000
	$(VENV)/bin/python bench/toss_campaign.py --trials $(TRIALS) --out $(OUT)/toss

# The GESTURE figures of docs/GESTURES.md (docs/gestures/*.png), from lockstep SITL flights.
gestures: $(STAMP)
	$(VENV)/bin/python bench/gestures.py --out docs/gestures

# The §4.2.3 study of docs/FLEETS.md (PSO, APF, MPC from the same 20 random starts): rewrites its
# table and docs/fleets/*.png; the campaign rows of each method in $(OUT)/fleets.
fleets: $(STAMP)
	$(VENV)/bin/python bench/fleets.py --trials 20 --seed 0 --out $(OUT)/fleets

clean:
	rm -rf $(VENV) $(OUT) *.egg-info build sitl/_quadrotor_step.*.so

# The long runs of docs/RELIABILITY.md (about 1.5 h on 2 cores): signed links under attack, 10^6
# mutated packets into each process, every failsafe over 20 seeds, kill -9 in the air, the soak.
reliability: $(STAMP)
	$(VENV)/bin/python bench/signing.py --frames 100000
	$(VENV)/bin/python bench/fuzz.py
	$(VENV)/bin/python bench/faults.py --seeds 20
	$(VENV)/bin/python bench/restart.py --trials 20 --processes 5
	$(VENV)/bin/python bench/soak.py --minutes 30 --vehicles 10
