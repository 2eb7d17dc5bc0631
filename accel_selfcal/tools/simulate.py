"""``accel-selfcal simulate SCENARIO --out BAG``: write a simulated recording as a bag.

The bag has ``/accel/raw`` (8-bit counts), ``/accel/truth`` (g), ``/activity/label`` and
``/accel/factory_calibration``, and the simulator's facts (scenario, seed, the sensor's
true calibration) in the ``accel_selfcal.recording`` MCAP metadata record.
"""
import shutil
import sys
from pathlib import Path
from accel_selfcal.tools.argtypes import int_at_least, positive_float

#: Kept in step with accel_selfcal.sim.scenarios.SCENARIOS (checked by the tests), so the
#: parser does not import the simulator.
SCENARIOS = ('showcase', 'rotational', 'drift', 'freeliving', 'shortwaist')


def add_arguments(parser):
    """Register the arguments of ``simulate``."""
    parser.add_argument('scenario', choices=SCENARIOS,
                        help='what the wearer does (the seed picks the sensor)')
    parser.add_argument('--out', required=True, metavar='BAG',
                        help='bag directory to write (must not exist, unless --force)')
    parser.add_argument('--seed', type=int_at_least(0), default=0, metavar='N',
                        help='picks the sensor: the same seed is the same sensor (default 0)')
    parser.add_argument('--duration', type=positive_float, default=None, metavar='S',
                        help='seconds (default: the scenario\'s own length)')
    parser.add_argument('--rate', type=positive_float, default=20.0, metavar='HZ',
                        help='sample rate in Hz (default 20, the ZSTAR\'s)')
    parser.add_argument('--sensor', choices=('zstar', 'generic_si'), default='zstar',
                        help='zstar: 8-bit counts (default); generic_si: a consumer MEMS '
                             'accelerometer already in m/s^2 (try --rate 100)')
    parser.add_argument('--cross-axis', type=float, default=1.0, metavar='K',
                        help="scale the sensor's cross-axis terms: 1 as drawn (default), "
                             '0 a sensor without them, 2 their spread doubled')
    parser.add_argument('--force', action='store_true',
                        help='replace an existing bag at --out')


def run(args):
    """Simulate and write the bag; return the exit status."""
    from accel_selfcal.bag import BagError, write_recording
    from accel_selfcal.sim.scenarios import simulate

    out = Path(args.out)
    if out.exists() or out.is_symlink():
        if not args.force:
            raise BagError(f'{out} exists; use --force to replace it')
        remove_bag(out)
    recording = simulate(args.scenario, seed=args.seed, duration=args.duration,
                         rate_hz=args.rate, sensor=args.sensor,
                         cross_axis=args.cross_axis)
    write_recording(out, recording)
    sys.stderr.write(f'simulate: wrote {out} ({len(recording)} samples, '
                     f'{len(recording) / recording.rate_hz:.0f} s of {args.scenario}, '
                     f'seed {args.seed})\n')
    return 0


def remove_bag(path):
    """Remove the bag at ``path``; refuse anything that does not look like one.

    A bag is a directory holding ``metadata.yaml`` and nothing but bag files, or a single
    ``.mcap`` file. Anything else raises BagError, so ``--force`` never removes a
    directory of other files by mistake.
    """
    from accel_selfcal.bag import BagError

    path = Path(path)
    if path.is_file() and path.suffix == '.mcap':
        path.unlink()
        return
    if path.is_dir() and not path.is_symlink() and (path / 'metadata.yaml').is_file():
        allowed = {'.mcap', '.yaml', '.db3', '.zstd', '.tmp'}
        others = [p.name for p in path.iterdir() if p.is_dir() or p.suffix not in allowed]
        if not others:
            shutil.rmtree(path)
            return
    raise BagError(f'{path} exists and is not a bag; not removing it')
