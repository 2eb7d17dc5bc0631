"""Every firmware figure in one run: sizes, simulator cycles and stack, callgrind, agreement.

Called by ``make -C firmware report`` after the builds. Writes
docs/results/firmware_report.txt and .json through bench/_results.py (command, commit,
date, load, cores) and ends with one JSON line.

    python report.py [--sim-json build/sim/sim_results.json]
                     [--sim-full-json build/simfull/sim_results.json] [--callgrind-only]
"""
import argparse
import json
import pathlib
import re
import subprocess
import sys
import tempfile

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
import fwlib  # noqa: E402
import sim_run  # noqa: E402

sys.path.insert(0, str(fwlib.REPO / 'bench'))
BUILD = fwlib.FIRMWARE / 'build'
#: The budget of the issue: a 20 Hz, 3-axis loop on an 8 MHz bus.
BUDGET_CYCLES = 8_000_000 // 20
S08_FLASH, S08_RAM = 8192, 512
#: The part the host's settings are sized for on the HCS08 (Makefile FULL_LAYOUT).
S08FULL_FLASH, S08FULL_RAM = 16384, 1024
#: First address after the MC9S08QG8's RAM (0x0060-0x025F).
S08_RAM_END = 0x0260


def sdcc_area_end(map_path, area):
    """Return the first address after ``area`` in an SDCC (aslink) map."""
    for line in pathlib.Path(map_path).read_text().splitlines():
        m = re.match(r'^(\w+)\s+([0-9A-F]{8})\s+([0-9A-F]{8}) =', line)
        if m and m.group(1) == area:
            return int(m.group(2), 16) + int(m.group(3), 16)
    return None


def sdcc_areas(map_path):
    """Return {area: bytes} from an SDCC (aslink) map."""
    out = {}
    for line in pathlib.Path(map_path).read_text().splitlines():
        m = re.match(r'^(\w+)\s+([0-9A-F]{8})\s+([0-9A-F]{8}) =\s+(\d+)\. bytes', line)
        if m:
            out[m.group(1)] = out.get(m.group(1), 0) + int(m.group(4))
    return out


def arm_sizes(target):
    """Return (flash, static RAM, stack) of a Cortex-M image from size -A and stack.txt."""
    sec = {}
    for line in (BUILD / target / 'size.txt').read_text().splitlines():
        parts = line.split()
        if len(parts) >= 2 and parts[0].startswith('.') and parts[1].isdigit():
            sec[parts[0]] = int(parts[1])
    stack = int((BUILD / target / 'stack.txt').read_text().split()[0])
    flash = sec.get('.text', 0) + sec.get('.data', 0)
    static = sec.get('.data', 0) + sec.get('.bss', 0)
    return flash, static, stack


def callgrind(settings, raw):
    """Return host instructions per sample of fw_bench -q over ``raw`` (callgrind, Ir)."""
    with tempfile.TemporaryDirectory() as tmp:
        tmp = pathlib.Path(tmp)
        inp = tmp / 'in.bin'
        inp.write_bytes(sim_run.stream(settings, raw))
        totals = []
        for n, data in ((0, sim_run.stream(settings, raw[:0])), (len(raw), inp.read_bytes())):
            path = tmp / f'in{n}.bin'
            path.write_bytes(data)
            out = tmp / f'cg{n}.out'
            subprocess.run(['valgrind', '--tool=callgrind', f'--callgrind-out-file={out}',
                            str(BUILD / 'host' / 'fw_bench'), '-q'], stdin=path.open('rb'),
                           capture_output=True, check=True)
            text = out.read_text()
            m = re.search(r'^(?:summary|totals):\s+(\d+)', text, re.M)
            totals.append(int(m.group(1)))
    # the difference removes start-up and reading the settings; what is left includes
    # reading 3 bytes per sample from stdin (getchar), as a sensor driver would
    return (totals[1] - totals[0]) / len(raw)


def agreement(lib_path, settings, vectors):
    """Return per-vector agreement of a host build with the Python core."""
    lib = fwlib.load_lib(lib_path)
    out = {}
    for name, raw in vectors:
        host = fwlib.run_host(lib, settings, raw)
        ref = fwlib.run_python(settings, raw)
        out[name] = fwlib.compare(settings, host, ref)
    return out


def main(argv=None):
    """Collect and print every figure; write the result files."""
    from _results import Results
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument('--sim-json', type=pathlib.Path, default=BUILD / 'sim' / 'sim_results.json')
    ap.add_argument('--sim-full-json', type=pathlib.Path,
                    default=BUILD / 'simfull' / 'sim_results.json')
    ap.add_argument('--callgrind-only', action='store_true')
    args = ap.parse_args(argv)
    settings = fwlib.Settings()
    vectors = fwlib.sim_vectors() + fwlib.real_vectors()
    if args.callgrind_only:
        print('host instructions per sample:', callgrind(settings, vectors[0][1]))
        return 0
    with Results('firmware_report') as res:
        fig = res.figures
        # -- MC9S08QG8
        areas = sdcc_areas(BUILD / 's08' / 's08.map')
        flash_areas = ('CODEIVT0', 'GSINIT0', 'GSINIT', 'GSFINAL', 'CSEG', 'CONST', 'XINIT')
        s08_flash = sum(areas.get(a, 0) for a in flash_areas)
        s08_static = sum(areas.get(a, 0) for a in ('DSEG', 'OSEG', 'XSEG', 'BSEG'))
        sim = json.loads(args.sim_json.read_text()) if args.sim_json.exists() else None
        print('== MC9S08QG8 (SDCC -ms08 --stack-auto, FW_FINE_SHIFT=4, FW_CLUSTERS=0), from '
              'build/s08/s08.map')
        print(f'flash: {s08_flash} B of {S08_FLASH} (code, constants, start-up, vector)')
        print(f'RAM static: {s08_static} B (state, SDCC registers; areas {areas})')
        fig['s08_flash_bytes'] = s08_flash
        fig['s08_static_ram_bytes'] = s08_static
        if sim is None:
            res.skip('s08 simulator figures', 'no build/sim/sim_results.json: run make sim-test')
            stack = None
        else:
            stack = sim['stack_bytes']
            fig['s08_stack_bytes_measured'] = stack
            fig['s08_ram_bytes'] = s08_static + stack
            fig['s08_cycles_per_sample_mean'] = round(sim['cycles_mean'], 1)
            fig['s08_cycles_per_sample_max'] = sim['cycles_max']
            fig['s08_budget_cycles_per_sample'] = BUDGET_CYCLES
            fig['s08_mean_budget_percent'] = round(100.0 * sim['cycles_mean'] / BUDGET_CYCLES, 2)
            fig['s08_max_budget_percent'] = round(100.0 * sim['cycles_max'] / BUDGET_CYCLES, 1)
            fig['s08_sim_samples'] = sim['samples']
            fig['s08_sim_identical_to_host'] = sim['identical_to_host']
            not_closing = max(v['cycles_max_not_closing'] for v in sim['vectors'].values())
            fig['s08_cycles_max_not_window_closing'] = not_closing
            print(f'deepest stack measured in uCsim (paint): {stack} B')
            print(f'RAM: {s08_static + stack} B of {S08_RAM} (static + deepest stack)')
            # the layout itself: the statics end below the deepest stack (RAM 0x60-0x25F)
            end = sdcc_area_end(BUILD / 's08' / 's08.map', 'XSEG')
            fig['s08_static_end_address'] = end
            fig['s08_stack_room_bytes'] = S08_RAM_END - end
            fig['s08_layout_fits'] = end is not None and end + stack <= S08_RAM_END
            print(f'layout: statics end at 0x{end:04x}, {S08_RAM_END - end} B left for the '
                  f'stack down from 0x{S08_RAM_END - 1:04x}: fits {fig["s08_layout_fits"]}')
            print(f'cycles per sample in shc08 -t HCS08 over {sim["samples"]} samples: '
                  f'mean {sim["cycles_mean"]:.0f} ({fig["s08_mean_budget_percent"]} % of '
                  f'{BUDGET_CYCLES}), worst {sim["cycles_max"]} (a window-closing sample, '
                  f'{fig["s08_max_budget_percent"]} %); worst other sample {not_closing}')
            for name, v in sim['vectors'].items():
                print(f'  {name}: {v["samples"]} samples, mean {v["cycles_mean"]:.0f}, '
                      f'max {v["cycles_max"]}, identical to host: {v["identical_to_host"]}')
        # -- the host's settings on the same HCS08 core (a 16 KB / 1 KB part)
        full_areas = sdcc_areas(BUILD / 's08full' / 's08.map')
        full_flash = sum(full_areas.get(a, 0) for a in flash_areas)
        full_static = sum(full_areas.get(a, 0) for a in ('DSEG', 'OSEG', 'XSEG', 'BSEG'))
        fig['s08full_flash_bytes'] = full_flash
        fig['s08full_static_ram_bytes'] = full_static
        simf = (json.loads(args.sim_full_json.read_text())
                if args.sim_full_json.exists() else None)
        print(f'== HCS08 with the host\'s settings (FW_FINE_SHIFT=5, FW_CLUSTERS=8), sized for '
              f'{S08FULL_FLASH // 1024} KB flash / {S08FULL_RAM} B RAM, from '
              f'build/s08full/s08.map: flash {full_flash} B, RAM static {full_static} B')
        if simf is None:
            res.skip('s08full simulator figures',
                     'no build/simfull/sim_results.json: run make sim-full-test')
        else:
            fig['s08full_stack_bytes_measured'] = simf['stack_bytes']
            fig['s08full_ram_bytes'] = full_static + simf['stack_bytes']
            fig['s08full_cycles_per_sample_mean'] = round(simf['cycles_mean'], 1)
            fig['s08full_cycles_per_sample_max'] = simf['cycles_max']
            fig['s08full_mean_budget_percent'] = round(
                100.0 * simf['cycles_mean'] / BUDGET_CYCLES, 2)
            fig['s08full_max_budget_percent'] = round(
                100.0 * simf['cycles_max'] / BUDGET_CYCLES, 1)
            fig['s08full_sim_samples'] = simf['samples']
            fig['s08full_sim_identical_to_host'] = simf['identical_to_host']
            print(f'  RAM {full_static + simf["stack_bytes"]} B (static + deepest stack '
                  f'{simf["stack_bytes"]} B measured in uCsim); cycles over {simf["samples"]} '
                  f'samples: mean {simf["cycles_mean"]:.0f} '
                  f'({fig["s08full_mean_budget_percent"]} %), worst {simf["cycles_max"]} '
                  f'({fig["s08full_max_budget_percent"]} %)')
            for name, v in simf['vectors'].items():
                print(f'  {name}: {v["samples"]} samples, mean {v["cycles_mean"]:.0f}, '
                      f'max {v["cycles_max"]}, identical to the default host build: '
                      f'{v["identical_to_host"]}')
        # -- Cortex-M
        for target, key in (('m0plus', 'm0plus'), ('m4f', 'm4f')):
            flash, static, stack_arm = arm_sizes(target)
            fig[f'{key}_flash_bytes'] = flash
            fig[f'{key}_ram_bytes'] = static + stack_arm
            fig[f'{key}_stack_bytes'] = stack_arm
            print(f'== {target} (arm-none-eabi-gcc -Os, FW_FINE_SHIFT=5, FW_CLUSTERS=8): '
                  f'flash {flash} B, RAM {static + stack_arm} B (.data+.bss {static}, '
                  f'deepest stack {stack_arm} from -fcallgraph-info)')
        # -- host
        ipc = callgrind(settings, vectors[0][1])
        fig['host_instructions_per_sample'] = round(ipc, 1)
        print(f'== host (gcc -O2): {ipc:.1f} instructions per sample (callgrind, '
              f'{vectors[0][0]}, {len(vectors[0][1])} samples)')
        # -- agreement with the Python core
        ok = True
        within = {}
        for label, lib in (('default', fwlib.LIB),
                           ('s08', fwlib.LIB.with_name('libaccel_fw_s08.so'))):
            agree = agreement(lib, settings, vectors)
            fig[f'agreement_{label}'] = agree
            fig[f'agreement_max_counts_{label}'] = {
                name: round(a['out_err_count_equiv'], 2) for name, a in agree.items()}
            within[label] = all(a['out_err_count_equiv'] <= 1.0 for a in agree.values())
            print(f'== agreement with the Python core, host build {label}'
                  + (' (the host and Cortex-M build: FW_FINE_SHIFT=5, FW_CLUSTERS=8)'
                     if label == 'default' else
                     " (the S08 image's settings: FW_FINE_SHIFT=4, FW_CLUSTERS=0)"))
            for name, a in agree.items():
                print(f'  {name}: flags identical {a["flags_identical"]}, medians identical '
                      f'{a["medians_identical_windows"]}/{a["medians_learned_windows"]} '
                      f'windows (max error {a["median_max_abs_error_counts"]} counts), '
                      f'{a["medians_identical_warm_windows"]}/{a["medians_warm_windows"]} '
                      f'once warm, L rel. error max {a["length_rel_error_max"]:.3f} '
                      f'({a["length_rel_error_max_warm"]:.3f} once warm; within bound '
                      f'{a["length_within_bound"]}), output max '
                      f'{a["out_err_count_equiv"]:.2f} count-equivalents, '
                      f'{100 * a["out_within_1_fraction"]:.2f} % of samples within 1')
                ok &= a['flags_identical'] and a['medians_exact_flag_wrong'] == 0 \
                    and a['length_within_bound']
        # detector, medians and length as documented on both builds; the output within one
        # count-equivalent on every sample of every vector on the default build
        fig['output_within_1_count_default'] = within['default']
        fig['output_within_1_count_s08'] = within['s08']
        fig['vectors_agree'] = bool(ok and within['default']
                                    and (sim is None or sim['identical_to_host'])
                                    and (simf is None or simf['identical_to_host']))
        fig['vectors'] = [name for name, _ in vectors]
        fig['targets_met'] = {
            's08_flash': s08_flash <= S08_FLASH,
            's08_ram': None if stack is None
            else s08_static + stack <= S08_RAM and fig['s08_layout_fits'],
            's08_mean_cycles_below_5_percent': None if sim is None
            else sim['cycles_mean'] < 0.05 * BUDGET_CYCLES,
            'output_within_1_count_every_sample_default': within['default'],
            'output_within_1_count_every_sample_s08': within['s08'],
            's08full_fits_16k_1k': None if simf is None
            else full_flash <= S08FULL_FLASH
            and full_static + simf['stack_bytes'] <= S08FULL_RAM,
            's08full_identical_to_default_host': None if simf is None
            else simf['identical_to_host'],
        }
        print('targets met:', json.dumps(fig['targets_met']))
    return 0


if __name__ == '__main__':
    sys.exit(main())
