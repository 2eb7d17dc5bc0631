"""accel-selfcal record (work in progress)."""
import sys


def add_arguments(parser):
    """Register the arguments of ``record``."""
    parser.add_argument('rest', nargs='*')


def run(args):
    """Run ``record``."""
    sys.stderr.write('record: not available yet\n')
    return 2
