"""``python -m accel_selfcal``: the ``accel-selfcal`` command line."""
import sys

from accel_selfcal.cli import main

sys.exit(main())
