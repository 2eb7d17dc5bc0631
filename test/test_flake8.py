"""flake8 over the package, tests, benches and launch files (as ament_flake8 does)."""
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]


#: What is linted, in two halves of about the same size (each a test of its own, so no
#: one test holds the suite for the whole tree's 10 s).
PARTS = {'package': ('accel_selfcal', 'setup.py', 'launch'),
         'tests_and_benches': ('test', 'bench', 'firmware/tools')}


def test_the_parts_cover_what_ament_flake8_would():
    assert sorted(sum(PARTS.values(), ())) == sorted(
        ('accel_selfcal', 'test', 'bench', 'launch', 'setup.py', 'firmware/tools'))


@pytest.mark.linter
@pytest.mark.parametrize('part', sorted(PARTS))
def test_flake8(part):
    targets = [str(REPO / d) for d in PARTS[part] if (REPO / d).exists()]
    assert targets
    proc = subprocess.run([sys.executable, '-m', 'flake8', '--config', str(REPO / 'setup.cfg'),
                           *targets], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, 'flake8 found problems:\n' + proc.stdout + proc.stderr
