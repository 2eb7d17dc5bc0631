"""A short seeded run of the offline fuzz harness (test/fuzz_harness.py), every input form.

The forms run in three groups (text files; binary files and bags; the cohort forms), each
a test of its own.
Each case is damaged input through ``accel-selfcal calibrate --json`` in a process of its
own; the contract (no signal, traceback or hang; exit 0/2/3; one JSON object; one line on
stderr; the undamaged numbers wherever the damage cannot be another valid input) is the
harness's ``judge``. The long run is ``make fuzz`` (docs/results/fuzz.txt).
"""
import json
import pathlib
import subprocess
import sys

import pytest

HARNESS = pathlib.Path(__file__).resolve().parent / 'fuzz_harness.py'


#: The forms in three runs (each on its own well under 10 s): the text files and the
#: binary files and bags, 4 cases a form (each group reaches refusals and undamaged
#: answers by then), and the cohort forms, whose case is a whole cohort, 6 cases a form
#: (the first of them that reach a refusal). The long run is ``make fuzz``.
GROUPS = {
    'text': ['csv', 'csv_semicolon_decimal_comma', 'tsv_ms', 'csv_headerless',
             'csv_datetime', 'actigraph'],
    'binary': ['csv_gz', 'npy', 'npz', 'rosbag2_dir', 'mcap'],
    'cohort': ['cohort_dir', 'resume_cache'],
}
CASES_PER_FORM = {'text': 4, 'binary': 4, 'cohort': 6}


def test_the_groups_hold_every_form():
    sys.path.insert(0, str(HARNESS.parent))
    import fuzz_harness as fh
    names = [f.name for f in fh.make_forms()]
    assert len(names) == 13 and sorted(names) == sorted(sum(GROUPS.values(), []))


# the cohort forms are slow by nature (each case a whole cohort through a process pool:
# 10 CPU-s for the group): make test-all and make fuzz run them, make test the file forms
@pytest.mark.parametrize('group', [pytest.param(g, marks=pytest.mark.slow) if g == 'cohort'
                                   else g for g in sorted(GROUPS)])
def test_fuzz_short_seeded_run_every_form_keeps_the_contract(tmp_path, group):
    forms = GROUPS[group]
    per = CASES_PER_FORM[group]
    proc = subprocess.run([sys.executable, str(HARNESS), '--cases', str(per * len(forms)),
                           '--seed', '26', '--cycle', '--json', '--timeout', '60', '--keep',
                           str(tmp_path / 'failed'), '--forms', *forms],
                          capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert sorted(out['per_form']) == sorted(forms) and all(
        sum(v.values()) >= per for v in out['per_form'].values())
    bad = [c for c in out['failure_cases'] if c['outcome'] != 'known_issue28']
    assert out['failures'] == 0 and not bad, json.dumps(bad, indent=1)[:4000]
    # the damage reached each layer: some cases refused, some read to the same numbers
    assert out['outcomes'].get('exit2', 0) > 0 and out['outcomes'].get('ok_same', 0) > 0


def test_fuzz_judge_catches_what_breaks_the_contract():
    sys.path.insert(0, str(HARNESS.parent))
    import fuzz_harness as fh
    good = json.dumps({'offset': [1.0, 2.0, 3.0], 'sensitivity': [4.0, 5.0, 6.0]})
    base = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0]

    def judge(**kw):
        outcome = dict(dict(code=0, sig=None, out=good + '\n', err='', seconds=0.1), **kw)
        return fh.judge(fh.Outcome(**outcome), base, True, False)
    assert judge() == 'ok_same'
    assert judge(sig=11, code=None) == 'signal_SIGSEGV'
    assert judge(code=1, err='Traceback (most recent call last):\n  x\nKeyError: 1\n') \
        == 'traceback'
    assert judge(code=2, out='{"error": "x"}\n', err='one\ntwo\n') == 'stderr_not_one_line'
    assert judge(code=2, out='{"error": "x"}\n', err='bad input\n') == 'exit2'
    assert judge(out=good[:-5] + '\n') == 'stdout_not_json'
    assert judge(out=good.replace('6.0', '6.5') + '\n') == 'wrong_numbers'
    assert judge(out=good.replace('6.0', 'NaN') + '\n') == 'stdout_not_json'
    assert judge(code=1) == 'exit_1'
    assert judge(timed_out=True) == 'timeout'
