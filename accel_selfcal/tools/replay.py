"""accel-selfcal replay (work in progress)."""
import sys


def add_arguments(parser):
    """Register the arguments of ``replay``."""
    parser.add_argument('rest', nargs='*')


def run(args):
    """Run ``replay``."""
    sys.stderr.write('replay: not available yet\n')
    return 2
