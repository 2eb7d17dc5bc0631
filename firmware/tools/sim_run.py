"""Run test vectors inside uCsim's HCS08 simulator (shc08) and check them against the host.

For each vector: writes the input stream (targets/fw_io.h), runs the host runner of the
same settings on it (build/host/fw_bench_s08 for the QG8's image, build/host/fw_bench for
the host's settings) and the simulator image (build/sim/sim.ihx, build/simfull/sim.ihx)
inside ``shc08 -t HCS08`` with breakpoints on mark_begin/mark_end
around every fw_sample call, counts the cycles of each call (the simulator's "Simulated N
ticks" between the two stops, less the cycles of an empty mark pair), compares the output
streams byte for byte and reads the stack paint for the deepest stack.

    python sim_run.py [--max-samples N] [--json out.json] [--image IHX --host-bench EXE]
"""
import argparse
import json
import pathlib
import re
import subprocess
import sys
import tempfile

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import fwlib  # noqa: E402

BUILD = fwlib.FIRMWARE / 'build'
SIM_IHX = BUILD / 'sim' / 'sim.ihx'
HOST_BENCH = BUILD / 'host' / 'fw_bench_s08'   # the S08 image's settings
PAINT = 0xA5


def symbols(map_path):
    """Return {name: address} from an SDCC (aslink) map."""
    out = {}
    for line in pathlib.Path(map_path).read_text().splitlines():
        m = re.match(r'^\s*(?:C:)?\s*([0-9A-F]{8})\s+(\S+)', line)
        if m:
            out[m.group(2)] = int(m.group(1), 16)
    return out


def stream(settings, raw):
    """Return the input bytes of targets/fw_io.h for ``raw`` (N, 3) uint8."""
    cfg = settings.fw()
    head = bytearray([cfg.window])
    for val, size in ((cfg.s_num, 2), (cfg.s_den, 2), (cfg.min_d16, 4), (cfg.horizon, 2),
                      (cfg.warmup, 2), (cfg.prior_zero2, 2), (cfg.prior_k, 4),
                      (raw.shape[0], 4)):
        head += int(val).to_bytes(size, 'little')
    return bytes(head) + np.ascontiguousarray(raw, dtype=np.uint8).tobytes()


def run_vector(settings, raw, work, paint_lo, paint_hi, stack_top, timeout=1200,
               image=SIM_IHX, host_bench=HOST_BENCH):
    """Run one vector in the simulator and on the host; return the figures.

    ``image`` is the simulator image (its map beside it), ``host_bench`` the host runner
    built with the same settings.
    """
    image = pathlib.Path(image)
    sym = symbols(image.with_suffix('.map'))
    work = pathlib.Path(work)
    inp = work / 'in.bin'
    inp.write_bytes(stream(settings, raw))
    host = subprocess.run([str(host_bench)], stdin=inp.open('rb'), capture_output=True,
                          check=True).stdout
    out = work / 'sim_out.bin'
    n = raw.shape[0]
    # stop at mark_begin / mark_end: 2 stops per sample plus the empty calibration pair
    cmds = ['set error stack_overflow off',
            f'break 0x{sym["_mark_begin"]:04x}', f'break 0x{sym["_mark_end"]:04x}']
    cmds += ['run'] * (2 * n + 3)
    cmds += [f'dump rom 0x{paint_lo:04x} 0x{paint_hi - 1:04x}', 'quit']
    script = work / 'cmd.txt'
    script.write_text('\n'.join(cmds) + '\n')
    proc = subprocess.run(['shc08', '-t', 'HCS08', '-I',
                           f'if=rom[0x1800],in={inp},out={out}', str(image)],
                          stdin=script.open(), capture_output=True, text=True, timeout=timeout)
    text = proc.stdout
    ticks = [int(t) for t in re.findall(r'Simulated (\d+) ticks', text)]
    stops = re.findall(r'Stop at 0x([0-9a-f]+)', text)
    # ticks[0]: start -> first mark_begin; then pairs (begin -> end) and (end -> begin)
    begin, end = sym['_mark_begin'], sym['_mark_end']
    per = []
    for i in range(1, len(stops)):
        if int(stops[i - 1], 16) == begin and int(stops[i], 16) == end:
            per.append(ticks[i])
    per = np.asarray(per, dtype=np.int64)
    base = per[0]                    # the empty calibration pair
    cycles = per[1:] - base
    sim_bytes = out.read_bytes() if out.exists() else b''
    dump = re.findall(r'^0x([0-9a-f]{4})\s+((?:[0-9a-f]{2} )+)', text, re.M)
    mem = {}
    for addr, data in dump:
        for k, byte in enumerate(data.split()):
            mem[int(addr, 16) + k] = int(byte, 16)
    touched = [a for a in range(paint_lo, paint_hi) if mem.get(a, PAINT) != PAINT]
    deepest = (stack_top - min(touched)) if touched else 0
    closing = np.zeros(len(cycles), dtype=bool)
    w = settings.window
    closing[w - 1::w] = True
    return {
        'samples': int(n), 'cycles_measured': int(len(cycles)),
        'identical_to_host': bool(sim_bytes == host and len(cycles) == n),
        'sim_bytes': len(sim_bytes), 'host_bytes': len(host),
        'cycles_mean': float(cycles.mean()) if len(cycles) else None,
        'cycles_max': int(cycles.max()) if len(cycles) else None,
        'cycles_max_not_closing': int(cycles[~closing[:len(cycles)]].max())
        if len(cycles) else None,
        'mark_pair_cycles': int(base),
        'stack_bytes': int(deepest),
    }


def sim_vectors(max_samples):
    """Return the vectors the simulator runs: a prefix of each shared vector."""
    vecs = fwlib.sim_vectors() + fwlib.real_vectors()
    return [(name, raw[:max_samples]) for name, raw in vecs]


def main(argv=None):
    """Run every vector; print and optionally write the figures."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--max-samples', type=int, default=6000)
    ap.add_argument('--json', type=pathlib.Path)
    ap.add_argument('--paint-lo', type=lambda s: int(s, 0), required=True)
    ap.add_argument('--paint-hi', type=lambda s: int(s, 0), required=True)
    ap.add_argument('--stack-top', type=lambda s: int(s, 0), required=True)
    ap.add_argument('--image', type=pathlib.Path, default=SIM_IHX,
                    help='simulator image (its .map beside it)')
    ap.add_argument('--host-bench', type=pathlib.Path, default=HOST_BENCH,
                    help='host runner built with the same settings as the image')
    args = ap.parse_args(argv)
    settings = fwlib.Settings()
    results = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name, raw in sim_vectors(args.max_samples):
            res = run_vector(settings, raw, tmp, args.paint_lo, args.paint_hi, args.stack_top,
                             image=args.image, host_bench=args.host_bench)
            results[name] = res
            print(name, json.dumps(res), flush=True)
    all_cycles = [r for r in results.values() if r['cycles_mean'] is not None]
    total = sum(r['cycles_measured'] for r in all_cycles)
    summary = {
        'vectors': results,
        'identical_to_host': all(r['identical_to_host'] for r in results.values()),
        'cycles_mean': sum(r['cycles_mean'] * r['cycles_measured'] for r in all_cycles) / total
        if total else None,
        'cycles_max': max(r['cycles_max'] for r in all_cycles) if all_cycles else None,
        'stack_bytes': max(r['stack_bytes'] for r in results.values()) if results else 0,
        'samples': total,
    }
    print(json.dumps({k: v for k, v in summary.items() if k != 'vectors'}))
    if args.json:
        args.json.write_text(json.dumps(summary, indent=1) + '\n')
    return 0 if summary['identical_to_host'] else 1


if __name__ == '__main__':
    sys.exit(main())
