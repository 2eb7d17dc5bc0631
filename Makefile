# accel_selfcal: two commands on a fresh machine.
#   make demo   the main job on the embedded default (emulated ZSTAR -> driver -> calibrator)
#   make test   the test suite less what is slow by nature (about 1.5 minutes on 2 cores)
#   make test-all  everything, as CI runs it
# Both create .venv with the pinned requirements and the package (editable) on first use.

PYTHON ?= python3
VENV   ?= .venv
VPY    := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

# DDS stays on loopback: no multicast discovery onto the machine's network.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_DOMAIN_ID ?= 42
export RMW_IMPLEMENTATION ?= rmw_fastrtps_cpp
# ... and its sockets bound to 127.0.0.1 only (LOCALHOST limits discovery, not binding):
# a Fast DDS profile; `make demo FASTRTPS_DEFAULT_PROFILES_FILE=` opens it (README).
export FASTRTPS_DEFAULT_PROFILES_FILE ?= $(CURDIR)/config/dds/fastdds_loopback.xml
export PYTHONUNBUFFERED := 1
# Byte code is written (__pycache__, git-ignored) even where the environment says not to
# (PYTHONDONTWRITEBYTECODE=1 on this machine): pytest keeps its assertion-rewritten test
# modules there (rewriting the 120 files took 8 CPU-s in each worker, each run), and every
# process the suite starts (the command line's, the nodes') compiles each module once
# instead of once a process.
unexport PYTHONDONTWRITEBYTECODE
# numpy on (N, 3) arrays: BLAS threads only contend on 2 cores
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: demo test test-all lint bench mutations mutate soak fuzz venv clean peers-venv ros2-tools

venv: $(STAMP)

# (the compiled kernels' source too: numba's cache is per source file, so a changed kernel
# is warmed again here rather than compiled in the first test or demo that calls it; and
# the warm-up itself, which says what is warmed)
$(STAMP): requirements.txt requirements.lock setup.py accel_selfcal/core/_kernels_numba.py \
          accel_selfcal/core/warmup.py
	test -x $(VPY) || $(PYTHON) -m venv $(VENV)
	$(VPY) -m pip install -q --disable-pip-version-check -r requirements.txt -c requirements.lock
	$(VPY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e .
	# numba compiles its kernels once per clone (its cache sits beside the source): here,
	# not in the first run (about a minute; accel_selfcal/core/warmup.py)
	$(VPY) -m accel_selfcal.core.warmup
	# byte code once, here: the package's (each process the suite starts would compile
	# what it imports) and pytest's assertion-rewritten test modules (a collection writes
	# them; rewriting the suite's files took each worker 8 CPU-s in a fresh clone's first run)
	$(VPY) -m compileall -q accel_selfcal
	$(VPY) -m pytest test --collect-only -q -p no:cacheprovider > /dev/null
	touch $(STAMP)

# The ros2 command line (launch, launch_ros, ros2cli: no pip wheels exist) from the Jazzy
# sources in vendor/ (vendor/README.md), into the venv beside the Jazzy wheels.
ROS2_TOOLS_DIR := vendor/ros2-jazzy-python
ROS2_TOOLS := launch launch_ros rosidl_runtime_py ros2cli ros2launch ros2run ros2param \
              ros2topic ros2service ros2node ros2pkg
ROS2_STAMP := $(VENV)/.ros2-tools
ros2-tools: $(ROS2_STAMP)
$(ROS2_STAMP): $(STAMP) vendor/requirements.txt
	$(VPY) -m pip install -q --disable-pip-version-check -r vendor/requirements.txt
	$(VPY) -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation \
	    $(addprefix ./$(ROS2_TOOLS_DIR)/,$(ROS2_TOOLS))
	$(VPY) -c 'import pathlib, sysconfig; pathlib.Path(sysconfig.get_paths()["purelib"], "accel_selfcal_ros2_shims.pth").write_text("$(CURDIR)/$(ROS2_TOOLS_DIR)/shims\n")'
	$(VENV)/bin/ros2 --help > /dev/null
	touch $(ROS2_STAMP)

demo: $(STAMP)
	$(VPY) -m accel_selfcal demo $(DEMO_ARGS)

# Both on PYTEST_JOBS workers (pytest-xdist; 0 runs in this process), each test file whole on
# one worker (its module fixtures run once; the ROS domain id is each worker's own, see
# test/conftest.py), the longest files first (conftest.py's LONG_FIRST, kept in that order
# by --no-loadscope-reorder: no long file left to run alone at the end), then the slowest
# ten. make test leaves out the tests marked `slow` (pytest.ini: slow by nature, such as
# firmware simulator runs and wheel installs).
# Two workers on 2 cores (a third filled their waits, but the CPU-bound tests then took
# over 10 s each: 15.6 s for the fuzz harness's cohort run, against 7 s on two).
PYTEST_JOBS ?= 2
PYTEST_RUN = $(VPY) -m pytest test -n $(PYTEST_JOBS) --dist loadfile --no-loadscope-reorder --durations=10
test: $(STAMP)
	$(PYTEST_RUN) -m 'not slow' $(PYTEST_ARGS)

test-all: $(STAMP)
	$(PYTEST_RUN) $(PYTEST_ARGS)

lint: $(STAMP)
	$(VPY) -m pytest test -m linter $(PYTEST_ARGS)

# Every bench whose result file the docs quote (bench_gravity runs bench/throughput.py too);
# each writes docs/results/NAME.{txt,json} and says what it skipped (for example without
# the real recordings). Then the docs are refilled from the result files.
BENCHES ?= bench_core bench_bags bench_driver bench_node bench_units bench_gravity \
           convergence paper_table eval_bags sweep_detector sim_realism bench_fleet bench_cohort \
           bench_devices bench_models
bench: $(STAMP)
	for b in $(BENCHES); do echo "== bench/$$b.py"; $(VPY) bench/$$b.py || exit 1; done
	$(VPY) bench/bench_models.py --sections 5
	$(VPY) bench/update_docs.py

# The field's calibrators (skdh, actipy, wristpy; scipy with them) in a venv of their own
# (bench/anchors.py, bench/peers.py; benches make it on first use too).
peers-venv: $(STAMP)
	$(VPY) bench/peers.py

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

# The offline fuzz harness's long run (issue 26): FUZZ_CASES damaged inputs of every form,
# each in a process of its own; counts per form and outcome in docs/results/fuzz.txt.
FUZZ_CASES ?= 12000
fuzz: $(STAMP)
	$(VPY) test/fuzz_harness.py --cases $(FUZZ_CASES) --progress 1000

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
