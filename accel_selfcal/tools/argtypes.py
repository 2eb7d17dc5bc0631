"""argparse value types shared by the subcommands, and the options several of them take.

A bad value is exit 2 with a reason.
"""
import argparse
import math


def int_at_least(minimum):
    """Return an argparse type accepting integers >= ``minimum``."""
    def check(text):
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f'not an integer: {text!r}') from None
        if value < minimum:
            raise argparse.ArgumentTypeError(f'must be >= {minimum}, got {value}')
        return value
    check.__name__ = f'int_at_least_{minimum}'
    return check


def _finite_float(text, accept, rule):
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f'not a number: {text!r}') from None
    if not math.isfinite(value) or not accept(value):
        raise argparse.ArgumentTypeError(f'must be {rule}, got {text}')
    return value


def positive_float(text):
    """Return ``text`` as a finite float > 0, or raise argparse.ArgumentTypeError."""
    return _finite_float(text, lambda v: v > 0, '> 0')


def non_negative_float(text):
    """Return ``text`` as a finite float >= 0, or raise argparse.ArgumentTypeError."""
    return _finite_float(text, lambda v: v >= 0, '>= 0')


def add_profile_options(parser):
    """Add ``--sensor-profile`` and ``--sensors-file`` (the calibrator's two parameters)."""
    parser.add_argument('--sensor-profile', default='', metavar='NAME',
                        help='sensor profile of config/sensors.yaml (default: the one of '
                             'the input unit, as the calibrator)')
    parser.add_argument('--sensors-file', default='', metavar='FILE',
                        help='a YAML file of extra sensor profiles (docs/sensors.md)')


def add_detector_options(parser):
    """Add the activity detector's options to a subcommand's ``parser``.

    ``--window-size``, ``--threshold`` and gietzelt2008's ``--statistic``, as ``calibrate``
    and ``evaluate`` take them.
    """
    parser.add_argument('--window-size', type=int_at_least(2), default=None, metavar='N',
                        help="detector window in samples (default: the calibrator's)")
    parser.add_argument('--threshold', type=positive_float, default=None, metavar='S',
                        help="detector threshold s of equation (3) (default: the calibrator's)")
    parser.add_argument('--statistic', choices=('mean', 'median'), default='mean',
                        help='gietzelt2008 step 1 statistic (default mean)')
