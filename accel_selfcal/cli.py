"""The ``accel-selfcal`` command line: argparse over thin subcommand modules.

Each offline or bag subcommand lives in ``accel_selfcal/tools/<name>.py`` and provides
``add_arguments(parser)`` and ``run(args) -> int``; only the module of the subcommand
asked for is imported, so ``simulate``, ``calibrate`` and ``evaluate`` work without the
ROS 2 Python packages. The node subcommands (``driver``, ``calibrator``, ``emulator``,
``fleet``) hand the rest of the command line to the same ``main`` as the ``ros2 run``
executables ``zstar_driver``, ``calibrator``, ``zstar_emulator`` and ``fleet``.

Exit status (docs/interfaces.md): 0 on success, 2 on bad arguments or unreadable input,
3 when the data cannot support the calibration asked for; in both error cases a one-line
reason is the last line on standard error, and with ``--json`` standard output carries
one JSON object ``{"error": reason, "exit_code": status, "command": name}``.
"""
import argparse
import importlib
import json
import signal
import sys
import threading
import warnings

from accel_selfcal import __version__

#: subcommand -> (module, one-line help); each module has add_arguments() and run()
SUBCOMMANDS = {
    'demo': ('accel_selfcal.tools.demo',
             'emulated ZSTAR -> real driver and calibrator nodes, live status, summary'),
    'simulate': ('accel_selfcal.tools.simulate', 'write a simulated recording as a bag'),
    'record': ('accel_selfcal.tools.record', 'record live topics into an MCAP bag'),
    'replay': ('accel_selfcal.tools.replay',
               "run a bag's /accel/raw through the real calibrator node"),
    'evaluate': ('accel_selfcal.tools.evaluate', "the paper's figures and ours for a bag"),
    'calibrate': ('accel_selfcal.tools.calibrate',
                  'offline calibration of a recording (bag, CSV, Parquet, NumPy, device '
                  'file) or a folder of them'),
}

#: node subcommand -> (module with main(argv), ros2 run executable, one-line help)
NODES = {
    'driver': ('accel_selfcal.ros.driver_node', 'zstar_driver',
               'the ZSTAR serial driver node (args as for ros2 run, e.g. --ros-args ...)'),
    'calibrator': ('accel_selfcal.ros.calibrator_node', 'calibrator',
                   'the calibrator node (args as for ros2 run, e.g. --ros-args ...)'),
    'emulator': ('accel_selfcal.zstar.emulator', 'zstar_emulator',
                 'an emulated ZSTAR USB stick on a pseudo-terminal'),
    'fleet': ('accel_selfcal.ros.fleet', 'fleet',
              'many calibrators (and ZSTAR drivers) in one process, from one YAML file '
              '(--sensors FILE)'),
}

#: Modules whose absence means "the ROS 2 Python packages are not installed".
ROS_MODULES = ('rclpy', 'rcl_interfaces', 'sensor_msgs', 'std_msgs', 'std_srvs',
               'diagnostic_msgs', 'geometry_msgs', 'builtin_interfaces', 'rosgraph_msgs')
ROS_HINT = ("needs the ROS 2 Jazzy Python packages: pip install 'accel_selfcal[ros]' "
            '(Linux x86_64), or source /opt/ros/jazzy/setup.bash')

DESCRIPTION = ('Self-calibration of body-worn triaxial accelerometers (Gietzelt et al. '
               '2008): offline tools on bags and arrays, and the ROS 2 nodes.')
EPILOG = ('exit status: 0 success, 2 bad arguments or unreadable input, 3 the data cannot '
          'support the calibration asked for.\n'
          "'accel-selfcal COMMAND --help' for each; the node commands need the ROS 2 Jazzy "
          "Python packages (pip install 'accel_selfcal[ros]', or a sourced ROS install).")

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_INSUFFICIENT = 3


class _LastLine:
    """A text stream wrapper that passes writes through and remembers the last line."""

    def __init__(self, stream):
        self._stream = stream
        self.last = ''

    def write(self, text):
        lines = [ln for ln in str(text).splitlines() if ln.strip()]
        if lines:
            self.last = lines[-1]
        return self._stream.write(text)

    def __getattr__(self, name):
        return getattr(self._stream, name)


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        """Print the usage and a one-line reason; exit 2 (a JSON object with ``--json``)."""
        self.print_usage(sys.stderr)
        raise _Failure(EXIT_USAGE, f'{self.prog}: error: {message}')


class _Failure(Exception):
    """An error to report: exit status and one-line reason."""

    def __init__(self, code, reason):
        super().__init__(reason)
        self.code = code
        self.reason = reason


def version_text():
    """Return the ``--version`` line: package version, install location and Python."""
    import os
    import platform
    where = os.path.dirname(os.path.abspath(__file__))
    return (f'accel-selfcal {__version__} ({where}; Python {platform.python_version()} '
            f'{platform.machine()})')


def build_parser(command=None):
    """Return the top-level parser; only ``command``'s module is imported and registered.

    With ``command`` None (``--help``, no subcommand) nothing is imported: every
    subcommand is listed with its help line.
    """
    parser = _Parser(prog='accel-selfcal', description=DESCRIPTION,
                     epilog=EPILOG, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument('--version', action='version', version=version_text())
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    sub.required = True
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        p = sub.add_parser(name, help=help_text, description=help_text)
        if name == command:
            module = _import(name, module_name)
            module.add_arguments(p)
            p.set_defaults(_run=module.run)
    for name, (_, exe, help_text) in NODES.items():
        sub.add_parser(name, help=f'{help_text}; as `ros2 run accel_selfcal {exe}`',
                       add_help=False)
    return parser


def _import(command, module_name):
    try:
        return importlib.import_module(module_name)
    except ImportError as exc:
        if exc.name and exc.name.split('.')[0] in ROS_MODULES:
            raise _Failure(EXIT_USAGE, f'accel-selfcal {command}: {ROS_HINT} '
                           f'(No module named {exc.name!r})') from exc
        raise


def _command_of(argv):
    """Return the subcommand named in ``argv`` (the first word not an option), or None."""
    for word in argv:
        if not word.startswith('-'):
            return word
        if word in ('-h', '--help', '--version'):
            return None
    return None


def _report(failure, command, as_json):
    sys.stderr.write(failure.reason.rstrip('\n') + '\n')
    if as_json:
        _json_failure(failure.reason, failure.code, command)
    return failure.code


def _one_line(exc):
    """Return an exception's message on one line (a YAML parser's is several)."""
    return ' '.join(str(exc).split()) or type(exc).__name__


#: Exit status of a run stopped by SIGINT or SIGTERM (128 + the signal), and what its one
#: JSON object says.
_STOPPED = {130: 'interrupted (SIGINT)', 143: 'terminated (SIGTERM)'}


class _Terminated(BaseException):
    """SIGTERM, raised in the main thread as Ctrl-C is: files being written are removed."""


def _terminate(signum, frame):
    raise _Terminated()


def _json_failure(reason, code, command):
    sys.stdout.write(json.dumps({'error': reason, 'exit_code': int(code),
                                 'command': command}) + '\n')
    sys.stdout.flush()


def main(argv=None):
    """Run the command line; returns the exit status (``--help``/``--version``: exit 0)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    command = _command_of(argv)
    as_json = '--json' in argv
    if command in NODES:
        rest = argv[argv.index(command) + 1:]
        try:
            module = _import(command, NODES[command][0])
        except _Failure as failure:
            return _report(failure, command, False)
        try:
            return int(module.main(rest) or 0)
        except ImportError as exc:  # a node that imports ROS late (the fleet's main)
            if not (exc.name and exc.name.split('.')[0] in ROS_MODULES):
                raise
            return _report(_Failure(EXIT_USAGE, f'accel-selfcal {command}: {ROS_HINT} '
                                    f'(No module named {exc.name!r})'), command, False)
    try:
        args = build_parser(command).parse_args(argv)
    except _Failure as failure:
        # argparse's convention, kept: a usage error leaves through SystemExit(2)
        raise SystemExit(_report(failure, command, as_json)) from None
    from accel_selfcal.core.errors import InsufficientDataError
    as_json = bool(getattr(args, 'json', False))
    stderr = sys.stderr
    tee = sys.stderr = _LastLine(stderr)
    # SIGTERM (a scheduler's kill, systemd's stop) unwinds like Ctrl-C: a half-written
    # --apply or cohort file is removed, and the exit status says which signal (143)
    own = threading.current_thread() is threading.main_thread()   # (signals: its alone)
    previous = signal.signal(signal.SIGTERM, _terminate) if own else None
    try:
        with warnings.catch_warnings():
            # numpy's overflow notes on absurd input (1e300 counts): the reason or the
            # result says what went wrong, in one line
            warnings.simplefilter('ignore', RuntimeWarning)
            code = int(args._run(args) or 0)
    except InsufficientDataError as exc:
        code = EXIT_INSUFFICIENT
        tee.write(f'accel-selfcal {args.command}: {_one_line(exc)}\n')
    except _Failure as failure:
        code = failure.code
        tee.write(failure.reason + '\n')
    except (OSError, ValueError) as exc:   # a file that cannot be used, a bad value
        code = EXIT_USAGE
        tee.write(f'accel-selfcal {args.command}: {_one_line(exc)}\n')
    except ImportError as exc:
        if not (exc.name and exc.name.split('.')[0] in ROS_MODULES):
            raise
        code = EXIT_USAGE
        tee.write(f'accel-selfcal {args.command}: {ROS_HINT} (No module named {exc.name!r})\n')
    except KeyboardInterrupt:
        code = 130
    except _Terminated:
        code = 143
    finally:
        sys.stderr = stderr
        if own:   # (None: a handler not set from Python, put back as the default)
            signal.signal(signal.SIGTERM, signal.SIG_DFL if previous is None else previous)
    if as_json and code in _STOPPED:
        _json_failure(f'accel-selfcal {args.command}: {_STOPPED[code]}', code, args.command)
    elif as_json and code in (EXIT_USAGE, EXIT_INSUFFICIENT):
        _json_failure(tee.last or f'accel-selfcal {args.command}: failed', code, args.command)
    return code


if __name__ == '__main__':
    sys.exit(main())
