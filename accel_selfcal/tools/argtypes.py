"""argparse value types shared by the subcommands (a bad value is exit 2 with a reason)."""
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
