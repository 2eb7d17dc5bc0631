# accel_selfcal: two commands on a fresh machine.
#   make demo   the main job on the embedded default (emulated ZSTAR -> driver -> calibrator)
#   make test   the test suite
# Both create .venv with the pinned requirements and the package (editable) on first use.

PYTHON ?= python3
VENV   ?= .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

# DDS stays on loopback: no multicast discovery onto the machine's network.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
export PYTHONUNBUFFERED := 1
# numpy on (N, 3) arrays: BLAS threads only contend on 2 cores
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: demo test lint bench mutations mutate soak venv clean

venv: $(STAMP)

$(STAMP): requirements.txt requirements.lock setup.py
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q --disable-pip-version-check -r requirements.txt -c requirements.lock
	$(VPY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	touch $(STAMP)

demo: $(STAMP)
	$(VPY) -m accel_selfcal demo $(DEMO_ARGS)

test: $(STAMP)
	$(VPY) -m pytest test $(PYTEST_ARGS)

lint: $(STAMP)
	$(VPY) -m pytest test -m linter $(PYTEST_ARGS)

# Every bench whose result file the docs quote (bench_gravity runs bench/throughput.py too);
# each writes docs/results/NAME.{txt,json} and says what it skipped (for example without
# the real recordings). Then the docs are refilled from the result files.
BENCHES ?= bench_core bench_bags bench_driver bench_node bench_units bench_gravity \
           convergence paper_table eval_bags sweep_detector sim_realism bench_fleet bench_cohort
bench: $(STAMP)
	for b in $(BENCHES); do echo "== bench/$$b.py"; $(VPY) bench/$$b.py || exit 1; done
	$(VPY) bench/update_docs.py

# The suite's strength (hand mutations, each on a temporary copy) and the 10-minute soak.
mutations: $(STAMP)
	$(VPY) bench/mutations.py
# Mutation testing by a tool (mutmut, module by module against each one's tests, about an
# hour on 2 cores): docs/results/mutate.{txt,json}. MUTATE_ARGS='--only median' for some.
mutate: $(STAMP)
	$(VPY) -m pip install -q --disable-pip-version-check -r requirements-mutate.txt
	$(VPY) bench/mutate.py $(MUTATE_ARGS)
soak: $(STAMP)
	$(VPY) bench/soak.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
