"""Test-wide setup: DDS on loopback and a ROS domain of each test process's own.

Set here, before anything imports rclpy, so no test can multicast onto the machine's
network (check with ``cat /proc/net/igmp`` while tests run: no new group appears).
"""
import os
import pathlib

os.environ['ROS_AUTOMATIC_DISCOVERY_RANGE'] = 'LOCALHOST'
os.environ.pop('ROS_STATIC_PEERS', None)
os.environ.setdefault('RMW_IMPLEMENTATION', 'rmw_fastrtps_cpp')
os.environ.setdefault('OPENBLAS_NUM_THREADS', '1')
# ... and its sockets on 127.0.0.1 only (LOCALHOST limits discovery, not binding): the
# Fast DDS profile the Makefile and the demo use too (test/test_loopback.py checks).
os.environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = os.path.join(
    os.path.dirname(os.path.dirname(os.path.abspath(__file__))), 'config', 'dds',
    'fastdds_loopback.xml')


def _claim_domain_id():
    """Claim a ROS domain id (1..100) no other live process on this machine holds.

    Each id is guarded by an flock on a file in /tmp, held for this process's lifetime,
    so two concurrent test runs never share a domain (and never see each other's topics).
    """
    import fcntl
    start = os.getpid() % 100
    for i in range(100):
        domain = 1 + (start + i) % 100
        handle = open(f'/tmp/accel_selfcal_ros_domain_{domain}.lock', 'w')
        try:
            fcntl.flock(handle, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError:
            handle.close()
            continue
        globals()['_DOMAIN_LOCK'] = handle  # keep it open: the lock lives with the process
        return domain
    raise RuntimeError('no free ROS domain id in 1..100')


os.environ['ROS_DOMAIN_ID'] = str(_claim_domain_id())
# Keep ROS logs and state files (the calibrator's default state_file lives under ROS_HOME)
# inside the test run, never in the user's ~/.ros.
import tempfile  # noqa: E402
os.environ['ROS_HOME'] = tempfile.mkdtemp(prefix='accel_selfcal_test_ros_home_')
os.environ.setdefault('ROS_LOG_DIR', os.path.join(os.environ['ROS_HOME'], 'log'))

import pytest  # noqa: E402

REPO = pathlib.Path(__file__).resolve().parents[1]
# The real recordings: $ACCEL_SELFCAL_SHARED_DATA, else ../shared/data beside the repository
# (as accel_selfcal.realdata.shared_data_dir; not imported here, before the env is set up).
SHARED_DATA = pathlib.Path(os.environ.get('ACCEL_SELFCAL_SHARED_DATA')
                           or REPO.parent / 'shared' / 'data')
BAGS = REPO / 'bags'


@pytest.fixture
def shared_data():
    """Path of the real recordings (../shared/data); skip where it is not laid out."""
    if not SHARED_DATA.is_dir():
        pytest.skip(f'the real recordings are not present ({SHARED_DATA})')
    return SHARED_DATA


@pytest.fixture
def recorded_bars(monkeypatch):
    """The progress bars made during the test, each recording how it was made and its
    updates (test/bars.py); none draws."""
    from bars import record_bars
    return record_bars(monkeypatch)


@pytest.fixture
def ros_context():
    """A private rclpy Context, initialised for one test and shut down after it."""
    import rclpy
    ctx = rclpy.Context()
    rclpy.init(context=ctx)
    yield ctx
    ctx.try_shutdown()


# -- skips are failures in CI ----------------------------------------------------------------
#: Skips CI accepts: a prefix of the skip reason -> why it is acceptable. Any other skip
#: fails the run where ``CI=true`` (set by .ci/run) or ``ACCEL_SELFCAL_NO_SKIPS=1``, so a
#: missing dependency, bag or fixture cannot pass unnoticed.
ALLOWED_SKIPS = {
    'the real recordings are not present': 'the real recordings (../shared/data) are not '
    'part of the repository and cannot be fetched by CI; point ACCEL_SELFCAL_SHARED_DATA '
    'at them to run these tests',
    'launch is not installed': 'launch has no pip wheel (it comes with a ROS 2 Jazzy '
    'install); .ci/run runs test_launch_run.py again in the colcon workspace',
    'launch_ros is not installed': 'as launch: ros-jazzy-launch-ros is not on PyPI',
    'accel_selfcal is not in the ament index': 'test_launch_run.py needs the colcon-built, '
    'sourced package; .ci/run runs it there with ACCEL_SELFCAL_NO_SKIPS=all (no skip '
    'allowed), after make ros2-tools installs launch and launch_ros',
}


def _skips_fail():
    return (os.environ.get('CI', '').lower() == 'true'
            or os.environ.get('ACCEL_SELFCAL_NO_SKIPS') in ('1', 'all'))


def _skip_reason(report):
    longrepr = report.longrepr
    if isinstance(longrepr, tuple) and len(longrepr) == 3:
        return str(longrepr[2]).removeprefix('Skipped: ')
    return str(longrepr)


def _fail_skip(report):
    if not (report.skipped and _skips_fail()) or hasattr(report, 'wasxfail'):
        return
    reason = _skip_reason(report)
    # ACCEL_SELFCAL_NO_SKIPS=all: none allowed (.ci/run's launch test in the workspace)
    if os.environ.get('ACCEL_SELFCAL_NO_SKIPS') != 'all' and any(
            reason.startswith(prefix) for prefix in ALLOWED_SKIPS):
        return
    report.outcome = 'failed'
    report.longrepr = (f'skipped under CI: {reason} (provide what it needs, or add the reason '
                       'to ALLOWED_SKIPS in test/conftest.py with why)')


@pytest.hookimpl(hookwrapper=True)
def pytest_runtest_makereport(item, call):
    """Turn a skip into a failure under CI unless ALLOWED_SKIPS names its reason."""
    outcome = yield
    _fail_skip(outcome.get_result())


@pytest.hookimpl(hookwrapper=True)
def pytest_make_collect_report(collector):
    """The same for a module skipped at collection (``pytest.importorskip``)."""
    outcome = yield
    _fail_skip(outcome.get_result())


# -- the longest files first ------------------------------------------------------------------
#: The test files that take longest (seconds summed over their tests in `make test
#: --durations=0`: 20 s down to 5 s; test_windows compiles the numba kernel variants
#: that `make venv`'s warm-up leaves, about 6 s on a fresh clone), run first: the
#: Makefile's `--dist loadfile --no-loadscope-reorder` hands the files to the workers in
#: collection order, so no long file starts last and runs alone at the end (xdist's own
#: order, most tests first, put the one-test lint and fuzz files last). The other files
#: follow in their usual order.
LONG_FIRST = ('test_windows.py', 'test_driver_node.py', 'test_issue15.py', 'test_cohort.py',
              'test_fuzz_offline.py', 'test_record_replay.py',
              'test_signal_out.py', 'test_demo.py', 'test_calibrator_node.py',
              'test_fleet.py', 'test_frozen.py', 'test_zstar_emulator.py',
              'test_recordings.py', 'test_reader_faults.py')


def pytest_collection_modifyitems(config, items):
    """Put the tests of LONG_FIRST's files first, in its order (a stable sort)."""
    rank = {name: k for k, name in enumerate(LONG_FIRST)}
    items.sort(key=lambda item: rank.get(item.path.name, len(rank)))
