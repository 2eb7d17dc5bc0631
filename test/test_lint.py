"""The lint: what ament_flake8 and ament_pep257 check, by ruff (ruff.toml), and the rest.

ruff runs pycodestyle's and pyflakes' checks over the package, tests, benches, launch files
and CI scripts, and the pep257 docstring checks over the package and the launch files, in
about 0.3 CPU-s (flake8 and pydocstyle took 13 over the same tree). The one family of
flake8's checks that ruff does not have, continuation-line indentation (E12x, E13x), is
pycodestyle's own run, in ``make test-all`` (it tokenizes the whole tree: about 4.5 CPU-s).
"""
import json
import pathlib
import subprocess
import sys
import tomllib

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]
LINTED = ('accel_selfcal', 'test', 'bench', 'launch', 'firmware/tools', 'setup.py', '.ci')
#: what ruff.toml and pycodestyle leave out: the venv, colcon's folders, vendored sources,
#: research scripts kept as they ran (bench/studies)
EXCLUDED = ('bench/studies', 'vendor', 'build', 'install', 'log')


def _run(*argv, cwd=REPO):
    return subprocess.run([*argv], capture_output=True, text=True, cwd=cwd)


def test_the_settings_are_ament_s():
    conf = tomllib.loads((REPO / 'ruff.toml').read_text())
    assert conf['line-length'] == 99 and tuple(conf['extend-exclude']) == EXCLUDED
    lint = conf['lint']
    assert lint['pydocstyle']['convention'] == 'pep257'
    assert {'E', 'W', 'F', 'D'} <= set(lint['select'])
    # no docstring required, as ament_pep257; nothing else of pycodestyle's left out but
    # what flake8 leaves out by default
    assert set(lint['ignore']) == {'E226', 'D100', 'D101', 'D102', 'D103', 'D104', 'D105',
                                   'D106', 'D107', 'D203', 'D212', 'D404'}
    assert set(lint['per-file-ignores']) == {'test/**', 'bench/**', 'firmware/**', 'setup.py'}


@pytest.mark.linter
def test_ruff():
    proc = _run(sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format',
                'concise', *LINTED)
    assert proc.returncode == 0, 'ruff found problems:\n' + proc.stdout + proc.stderr


@pytest.mark.linter
def test_ruff_finds_what_flake8_and_pep257_would(tmp_path):
    # the same settings over a file with one of each kind of problem: none goes unseen
    (tmp_path / 'ruff.toml').write_text((REPO / 'ruff.toml').read_text())
    bad = tmp_path / 'pkg' / 'bad.py'
    bad.parent.mkdir()
    bad.write_text('"""Module."""\nimport os\n\n\ndef f(a,b):\n    """returns things"""\n'
                   '    x=a+b\n    if x == None:\n        pass\n    return  x \n'
                   'def g():\n    return undefined + "' + 'x' * 90 + '"\n\n\n')
    proc = _run(sys.executable, '-m', 'ruff', 'check', '--no-cache', '--output-format', 'json',
                'pkg', cwd=tmp_path)
    codes = {'F401', 'E231', 'E225', 'E711', 'E271', 'W291', 'E302', 'F821', 'E501',
             'W391', 'D400', 'D401', 'D403'}
    assert proc.returncode == 1
    found = {problem['code'] for problem in json.loads(proc.stdout)}
    assert codes <= found, proc.stdout


@pytest.mark.linter
@pytest.mark.slow
def test_continuation_lines():
    proc = _run(sys.executable, '-m', 'pycodestyle', '--select=E12,E13', '--max-line-length=99',
                '--exclude=' + ','.join(('.venv', '.git') + EXCLUDED), *LINTED)
    assert proc.returncode == 0, 'pycodestyle found problems:\n' + proc.stdout + proc.stderr
