"""``python -m accel_selfcal``: the ``accel-selfcal`` command line."""
import sys

from accel_selfcal.cli import main

if __name__ == '__main__':
    sys.exit(main())
