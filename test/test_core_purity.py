"""The core imports neither rclpy nor serial (checked in a fresh interpreter).

Every module of ``accel_selfcal.core`` is imported (walked, not listed: a module added
later is checked too); the optional compiled kernels (numba) are imported where numba is.
"""
import subprocess
import sys


def test_core_imports_no_ros_and_no_serial():
    code = ('import importlib, pkgutil, sys\n'
            'import accel_selfcal.core as core\n'
            'names = [m.name for m in pkgutil.walk_packages(core.__path__, core.__name__ + ".")]\n'
            'for name in names:\n'
            '    try:\n'
            '        importlib.import_module(name)\n'
            '    except ModuleNotFoundError as exc:\n'
            '        if exc.name not in ("numba", "llvmlite"):\n'
            '            raise\n'
            'assert len(names) > 20 and "accel_selfcal.core.gravity.streaming" in names\n'
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "serial"))\n'
            'print(",".join(bad))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ''
