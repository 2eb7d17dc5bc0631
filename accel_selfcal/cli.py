"""The ``accel-selfcal`` command line: argparse over thin subcommand modules.

Each subcommand lives in ``accel_selfcal/tools/<name>.py`` and provides
``add_arguments(parser)`` and ``run(args) -> int``. Exit status (interfaces.md): 0 on
success, 2 on bad arguments or unreadable input, 3 when the data cannot support the
calibration asked for; in both error cases a one-line reason goes to standard error.
"""
import argparse
import importlib
import sys

from accel_selfcal.core.errors import InsufficientDataError

#: subcommand -> (module, one-line help)
SUBCOMMANDS = {
    'demo': ('accel_selfcal.tools.demo',
             'emulated ZSTAR -> real driver and calibrator nodes, live status, summary'),
    'simulate': ('accel_selfcal.tools.simulate', 'write a simulated recording as a bag'),
    'record': ('accel_selfcal.tools.record', 'record live topics into an MCAP bag'),
    'replay': ('accel_selfcal.tools.replay',
               "run a bag's /accel/raw through the real calibrator node"),
    'evaluate': ('accel_selfcal.tools.evaluate', "the paper's figures and ours for a bag"),
    'calibrate': ('accel_selfcal.tools.calibrate', 'offline calibration of a whole bag'),
}

EXIT_OK = 0
EXIT_USAGE = 2
EXIT_INSUFFICIENT = 3


class _Parser(argparse.ArgumentParser):
    def error(self, message):
        """Print a one-line reason and exit 2 (``--help`` shows the usage)."""
        sys.stderr.write(f'{self.prog}: error: {message}\n')
        sys.exit(EXIT_USAGE)


def build_parser():
    """Return the top-level parser with every subcommand registered."""
    parser = _Parser(prog='accel-selfcal', description=__doc__.splitlines()[0])
    sub = parser.add_subparsers(dest='command', metavar='COMMAND', parser_class=_Parser)
    sub.required = True
    for name, (module_name, help_text) in SUBCOMMANDS.items():
        module = importlib.import_module(module_name)
        p = sub.add_parser(name, help=help_text, description=help_text)
        module.add_arguments(p)
        p.set_defaults(_run=module.run)
    return parser


def main(argv=None):
    """Run the command line; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except InsufficientDataError as exc:
        sys.stderr.write(f'accel-selfcal {args.command}: {exc}\n')
        return EXIT_INSUFFICIENT
    except (FileNotFoundError, IsADirectoryError, PermissionError, ValueError) as exc:
        sys.stderr.write(f'accel-selfcal {args.command}: {exc}\n')
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130


if __name__ == '__main__':
    sys.exit(main())
