"""What every node executable shares at start-up and shutdown (issue 15, docs/faults.md).

- :func:`startup_errors`: the one place that turns a start-up error (a bad ``-p`` value,
  a missing ``--params-file``, an unusable state file, an rcl argument it cannot parse)
  into a one-line message on standard error and exit status 2, never a traceback.
- :func:`warn_unknown_parameters`: a start-up parameter (``-p`` or params-file key) that
  no parameter declares gets a warning naming it and the closest declared name.
- :func:`stop_on_signals`: SIGINT, SIGTERM and SIGHUP (a closed terminal or ssh session)
  only set a flag, so the node is destroyed (and its state saved) outside any handler.
- :func:`run`: one node executable's life, from ``rclpy.init`` to its shutdown, with the
  above: the exit status of ``main``.
- :func:`wall_timer`: a timer on the steady (wall) clock, for persistence and diagnostics,
  which must run whatever the ROS clock does (``use_sim_time`` without ``/clock``).
"""
import contextlib
import difflib
import signal
import sys
import threading

import rclpy
from rclpy.clock import Clock, ClockType
from rclpy.exceptions import (InvalidParameterTypeException, InvalidParameterValueException,
                              ParameterException)

from accel_selfcal.core.errors import StateError

try:  # the rcl error type (argument parsing, params files)
    from rclpy._rclpy_pybind11 import RCLError
except ImportError:  # pragma: no cover - other rclpy layouts
    RCLError = RuntimeError

#: Start-up failures that are the user's input, not a bug: one line and exit 2.
STARTUP_ERRORS = (ValueError, TypeError, ParameterException, InvalidParameterTypeException,
                  InvalidParameterValueException, StateError, RCLError, OSError)

#: Exit status of a bad start-up (interfaces.md: 2 on bad arguments or unreadable input).
EXIT_BAD_STARTUP = 2

#: Signals that stop a node cleanly (its state saved).
STOP_SIGNALS = tuple(getattr(signal, name) for name in ('SIGINT', 'SIGTERM', 'SIGHUP')
                     if hasattr(signal, name))


class StartupFailed(SystemExit):
    """A start-up error, already reported in one line; its code is 2 (caught by ``main``)."""


def one_line(exc):
    """Return an exception as one line: rcl's source locations and newlines dropped."""
    text = str(exc) or type(exc).__name__
    for marker in (', at /', '\n'):
        cut = text.find(marker)
        if cut > 0:
            text = text[:cut]
    text = text.strip()
    if text.startswith('failed to initialize rcl: '):
        text = text[len('failed to initialize rcl: '):]
    return text


@contextlib.contextmanager
def startup_errors(name):
    """Turn a start-up error inside the block into ``name: reason`` and StartupFailed(2).

    StartupFailed is a SystemExit: a ``main`` catches it and returns 2, anything else
    exits with 2.

    Examples
    --------
    >>> try:
    ...     with startup_errors('calibrator'):
    ...         raise ValueError('window_size must be >= 2')
    ... except SystemExit as exc:
    ...     exc.code
    2
    """
    try:
        yield
    except STARTUP_ERRORS as exc:
        sys.stderr.write(f'{name}: cannot start: {one_line(exc)}\n')
        sys.stderr.flush()
        raise StartupFailed(EXIT_BAD_STARTUP) from None


def unknown_parameters(node):
    """Return ``[(name, closest declared name or None)]`` for undeclared overrides."""
    overrides = getattr(node, '_parameter_overrides', None) or {}
    declared = sorted(node._parameters)
    out = []
    for name in sorted(overrides):
        if name in declared or name.startswith('qos_overrides.'):
            continue
        close = difflib.get_close_matches(name, declared, n=1, cutoff=0.6)
        out.append((name, close[0] if close else None))
    return out


def warn_unknown_parameters(node):
    """Log a warning per start-up parameter no parameter of ``node`` declares; return them."""
    found = unknown_parameters(node)
    for name, close in found:
        hint = f'; did you mean {close!r}?' if close else ''
        node.get_logger().warning(
            f'start-up parameter {name!r} is not a parameter of {node.get_name()} and is '
            f'ignored{hint}')
    return found


def stop_on_signals(stop):
    """Make SIGINT, SIGTERM and SIGHUP set ``stop`` (a threading.Event); return the old ones.

    Restore with :func:`restore_signals`.
    """
    return {sig: signal.signal(sig, lambda signum, frame: stop.set()) for sig in STOP_SIGNALS}


def restore_signals(previous):
    """Put back the handlers :func:`stop_on_signals` replaced."""
    for sig, handler in previous.items():
        signal.signal(sig, handler)


def run(name, make_node, make_executor, spin, args=None):
    """Run one node executable until SIGINT, SIGTERM or SIGHUP; return its exit status.

    ``make_node()`` builds the node after ``rclpy.init(args)`` (rclpy's own signal handlers
    off: the signals only set the flag ``spin(executor, stop)`` checks, so the node is
    destroyed, and its state saved, outside any interrupted code); ``make_executor()``
    gives the executor it is added to. A start-up error (:func:`startup_errors`, under
    ``name``) is one line on standard error and exit 2; a normal shutdown, or the context
    shut down from outside, is 0. The node is destroyed, rclpy shut down and the old signal
    handlers put back whatever happens.
    """
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    stop = threading.Event()
    previous = stop_on_signals(stop)
    node = None
    try:
        with startup_errors(name):
            rclpy.init(args=args, signal_handler_options=SignalHandlerOptions.NO)
            node = make_node()
        executor = make_executor()
        executor.add_node(node)
        spin(executor, stop)
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    except StartupFailed as exc:
        return exc.code
    finally:
        if node is not None:
            node.destroy_node()
        rclpy.try_shutdown()
        restore_signals(previous)
    return 0


def wall_timer(node, period_s, callback):
    """Return a timer of ``node`` on the steady clock (fires whatever the ROS clock does)."""
    return node.create_timer(period_s, callback, clock=Clock(clock_type=ClockType.STEADY_TIME))
