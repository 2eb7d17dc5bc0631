"""The pip route as a new user takes it: build the wheel, install it into a fresh venv.

From a directory outside the clone: first without the ROS wheels (``accel-selfcal
--version``, ``simulate``, ``calibrate``, ``evaluate`` work; the node commands say what to
install), then with the ``ros`` extra (``demo --duration 60`` serves the bundled bag
installed under the venv's ``share/accel_selfcal/bags``). Dependencies are resolved as
pinned by requirements.lock, from the pip cache and the configured index.

Slow (a minute or two: two pip installs into one venv); ``make test`` runs it, and so
``.ci/run``. ``ACCEL_SELFCAL_SKIP_WHEEL=1`` skips it (say, offline without a warm cache).
"""
import json
import os
import pathlib
import shutil
import subprocess
import sys
import zipfile

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]

pytestmark = [pytest.mark.slow, pytest.mark.timeout(900),
              pytest.mark.skipif(os.environ.get('ACCEL_SELFCAL_SKIP_WHEEL') == '1',
                                 reason='ACCEL_SELFCAL_SKIP_WHEEL=1')]

#: What the clone holds that a wheel is built from (no .venv, no build output).
IGNORE = shutil.ignore_patterns('.venv', '.git', 'build', 'install', 'log', '*.egg-info',
                                '__pycache__', '.pytest_cache', '.hypothesis', 'out')


def _run(cmd, cwd, env=None, timeout=600, check=True):
    proc = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=timeout)
    if check:
        assert proc.returncode == 0, f'{cmd}: exit {proc.returncode}\n{proc.stderr[-3000:]}'
    return proc


@pytest.fixture(scope='module')
def wheel(tmp_path_factory):
    src = tmp_path_factory.mktemp('src') / 'accel_selfcal'
    shutil.copytree(REPO, src, ignore=IGNORE)
    dist = tmp_path_factory.mktemp('dist')
    _run([sys.executable, '-m', 'pip', 'wheel', '--no-deps', '--no-build-isolation',
          '--disable-pip-version-check', '-q', '-w', dist, src], cwd=src)
    wheels = list(dist.glob('accel_selfcal-*.whl'))
    assert len(wheels) == 1, wheels
    return wheels[0]


def test_wheel_metadata_and_contents(wheel):
    with zipfile.ZipFile(wheel) as zf:
        names = zf.namelist()
        meta_name = next(n for n in names if n.endswith('.dist-info/METADATA'))
        meta = zf.read(meta_name).decode()
        entry = zf.read(next(n for n in names if n.endswith('entry_points.txt'))).decode()
    head, _, body = meta.partition('\n\n')
    assert 'Requires-Python: >=3.10' in head
    assert 'License: Apache-2.0' in head and 'License-File: LICENSE' in head
    assert 'Platform: Linux x86_64' in head
    assert 'Description-Content-Type: text/markdown' in head
    assert body.strip().startswith('# accel_selfcal')      # the README
    for dep in ('numpy', 'pyserial', 'PyYAML', 'rosbags', 'mcap'):
        assert f'Requires-Dist: {dep}' in head, dep
    assert 'Requires-Dist: ros-jazzy-rclpy[fastrtps]==7.1.6; extra == "ros"' in head
    assert 'rclpy' not in ''.join(ln for ln in head.splitlines()
                                  if ln.startswith('Requires-Dist') and 'extra' not in ln)
    # one namespaced command on PATH; the ros2 run names stay out of it
    assert entry.split() == ['[console_scripts]', 'accel-selfcal', '=', 'accel_selfcal.cli:main']
    for f in ('share/accel_selfcal/bags/showcase/metadata.yaml',
              'share/accel_selfcal/LICENSE', 'share/accel_selfcal/launch/'
              'accel_selfcal.launch.py', 'share/accel_selfcal/config/calibrator.yaml'):
        assert any(n.endswith('.data/data/' + f) for n in names), f
    assert 'accel_selfcal/py.typed' in names  # the typed API (PEP 561)
    assert any(n.endswith('.dist-info/licenses/LICENSE') or n.endswith('.dist-info/LICENSE')
               for n in names)


def test_fresh_venv_without_then_with_ros(wheel, tmp_path):
    venv = tmp_path / 'venv'
    _run([sys.executable, '-m', 'venv', venv], cwd=tmp_path)
    bin_ = venv / 'bin'
    pip = [bin_ / 'python', '-m', 'pip', 'install', '-q', '--disable-pip-version-check',
           '-c', REPO / 'requirements.lock']
    work = tmp_path / 'elsewhere'        # outside the clone: nothing of it on sys.path
    work.mkdir()
    env = {k: v for k, v in os.environ.items() if k not in ('PYTHONPATH', 'VIRTUAL_ENV')}
    env['PATH'] = f'{bin_}{os.pathsep}{env.get("PATH", "")}'
    cli = [bin_ / 'accel-selfcal']

    _run(pip + [wheel], cwd=work, timeout=900)
    assert sorted(p.name for p in bin_.iterdir()
                  if p.name in ('accel-selfcal', 'calibrator', 'zstar_driver',
                                'zstar_emulator')) == ['accel-selfcal']
    version = _run(cli + ['--version'], cwd=work, env=env).stdout
    assert version.startswith('accel-selfcal 0.1.0 (') and str(venv) in version
    assert _run([bin_ / 'python', '-c', 'import rclpy'], cwd=work, env=env,
                check=False).returncode == 1
    _run(cli + ['simulate', 'showcase', '--out', 'show', '--duration', '300'], cwd=work,
         env=env)
    cal = json.loads(_run(cli + ['calibrate', 'show', '--method', 'gravity', '--json'],
                          cwd=work, env=env).stdout)
    assert cal['method'] == 'gravity' and len(cal['offset']) == 3
    report = json.loads(_run(cli + ['evaluate', 'show', '--json'], cwd=work, env=env).stdout)
    assert report['samples'] == 6000 and report['methods']
    node = _run(cli + ['driver', '--help'], cwd=work, env=env, check=False)
    assert node.returncode == 2 and "accel_selfcal[ros]" in node.stderr
    assert 'Traceback' not in node.stderr

    _run(pip + [f'{wheel}[ros]'], cwd=work, timeout=900)
    assert 'usage: ros2 run accel_selfcal zstar_driver' in _run(
        cli + ['driver', '--help'], cwd=work, env=env).stdout
    demo = _run(cli + ['demo', '--duration', '60', '--json', '--no-status'], cwd=work,
                env=env, timeout=600, check=False)
    summary = json.loads(demo.stdout)
    # exit 1 is the demo's own report of samples lost (it happens on a heavily loaded
    # machine, and is counted, not hidden): the installed package still ran end to end
    assert demo.returncode == 0 or (demo.returncode == 1 and summary['samples']['lost'] > 0
                                    and summary['samples']['calibrated'] > 0), demo.stderr
    bag = venv / 'share' / 'accel_selfcal' / 'bags' / 'showcase'
    assert 'simulator' not in demo.stderr, demo.stderr[-2000:]
    assert str(bag) in json.dumps(summary), 'the demo did not serve the installed bag'
