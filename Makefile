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

.PHONY: demo test lint bench venv clean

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

bench: $(STAMP)
	for b in bench/bench_*.py; do echo "== $$b"; $(VPY) $$b || exit 1; done

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
