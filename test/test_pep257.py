"""pep257 docstring checks over the package (as ament_pep257 does)."""
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]


@pytest.mark.linter
def test_pep257():
    proc = subprocess.run([sys.executable, '-m', 'pydocstyle', '--config',
                           str(REPO / 'setup.cfg'), 'accel_selfcal', 'launch'],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, 'pydocstyle found problems:\n' + proc.stdout + proc.stderr
