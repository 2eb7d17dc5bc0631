"""The core imports neither rclpy nor serial (checked in a fresh interpreter)."""
import subprocess
import sys

MODULES = ('calibration', 'detector', 'errors', 'median', 'metrics', 'pipeline', 'rotational',
           'selfcal', 'types', 'units', 'gravity')


def test_core_imports_no_ros_and_no_serial():
    code = ('import importlib, sys\n'
            'import accel_selfcal.core\n'
            f'for name in {MODULES!r}:\n'
            '    try:\n'
            '        importlib.import_module("accel_selfcal.core." + name)\n'
            '    except ModuleNotFoundError as exc:\n'
            '        if exc.name != "accel_selfcal.core." + name:\n'
            '            raise\n'
            'bad = sorted(m for m in sys.modules if m.split(".")[0] in ("rclpy", "serial"))\n'
            'print(",".join(bad))\n')
    out = subprocess.run([sys.executable, '-c', code], capture_output=True, text=True,
                         timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == ''
