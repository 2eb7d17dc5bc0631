"""flake8 over the package, tests, benches and launch files (as ament_flake8 does)."""
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.linter
def test_flake8():
    dirs = ('accel_selfcal', 'test', 'bench', 'launch', 'setup.py', 'firmware/tools')
    targets = [str(REPO / d) for d in dirs if (REPO / d).exists()]
    proc = subprocess.run([sys.executable, '-m', 'flake8', '--config', str(REPO / 'setup.cfg'),
                           *targets], capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, 'flake8 found problems:\n' + proc.stdout + proc.stderr
