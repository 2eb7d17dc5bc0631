"""Timing loops the benches share: best of N calls, and paired rounds of two conditions.

A ratio measured on a machine shared with other work means something only when both of its
sides ran under the same load. :func:`paired_rounds` measures two conditions back to back
in every round, their order alternating between rounds (neither always first), and
:func:`round_medians` takes each figure's median over the rounds, per condition.
"""
import time

import numpy as np


def best_of(fn, repeats=3, cpu=None):
    """Return (first call s, best of ``repeats`` further calls s, all calls).

    ``cpu`` (a list) receives the best CPU time of the calls (``time.process_time``).
    """
    t0 = time.perf_counter()
    fn()
    first = time.perf_counter() - t0
    runs, cpus = [], []
    for _ in range(repeats):
        t0, c0 = time.perf_counter(), time.process_time()
        fn()
        runs.append(time.perf_counter() - t0)
        cpus.append(time.process_time() - c0)
    if cpu is not None:
        cpu.append(min(cpus))
    return first, min(runs), runs


def paired_rounds(conditions, rounds, measure):
    """Return {condition: [cell per round]} of ``measure(condition, round)`` for two conditions.

    Round r measures ``conditions`` in their order when r is even, reversed when it is odd.
    ``measure`` returns the round's cell (a dict of figures), or None to stop: then None is
    returned (``measure`` has said why, e.g. with ``Results.skip``).
    """
    first, second = conditions
    cells = {first: [], second: []}
    for r in range(rounds):
        for cond in ((first, second) if r % 2 == 0 else (second, first)):
            cell = measure(cond, r)
            if cell is None:
                return None
            cells[cond].append(cell)
    return cells


def round_medians(cells):
    """Return {condition: {'rounds': its cells, 'median': {figure: median over rounds}}}.

    Only the numeric figures of the cells have a median (a status string has none).
    """
    out = {}
    for cond, rows in cells.items():
        med = {k: float(np.median([c[k] for c in rows])) for k in rows[0]
               if isinstance(rows[0][k], (int, float))}
        out[cond] = {'rounds': rows, 'median': med}
    return out


def paired_medians(conditions, rounds, measure):
    """Return :func:`round_medians` of :func:`paired_rounds` (None if ``measure`` stopped)."""
    cells = paired_rounds(conditions, rounds, measure)
    return None if cells is None else round_medians(cells)
