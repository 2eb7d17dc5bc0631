"""accel-selfcal demo (work in progress)."""
import sys


def add_arguments(parser):
    """Register the arguments of ``demo``."""
    parser.add_argument('rest', nargs='*')


def run(args):
    """Run ``demo``."""
    sys.stderr.write('demo: not available yet\n')
    return 2
