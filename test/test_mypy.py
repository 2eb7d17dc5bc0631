"""The typed public API: mypy over the modules setup.cfg lists, each public def annotated."""
import ast
import configparser
import pathlib
import subprocess
import sys

import pytest

REPO = pathlib.Path(__file__).resolve().parents[1]


def typed_modules():
    """Return the paths of the modules setup.cfg's ``[mypy] files`` lists (a package: its own)."""
    cfg = configparser.ConfigParser()
    cfg.read(REPO / 'setup.cfg')
    out = []
    for entry in cfg['mypy']['files'].replace('\n', ' ').split(','):
        path = REPO / entry.strip()
        if entry.strip():
            out.extend(sorted(path.rglob('*.py')) if path.is_dir() else [path])
    return out


def unannotated(path):
    """Return ``name: what is missing`` of each public function or method of a module.

    Public: not starting with ``_`` (``__init__`` and the other dunders count as their
    class's API), in the module or in a public class; ``self`` and ``cls`` need none.
    """
    tree = ast.parse(path.read_text(encoding='utf-8'))
    missing = []

    def check(fn, owner):
        name = f'{owner}{fn.name}'
        args = fn.args
        params = args.posonlyargs + args.args + args.kwonlyargs
        if owner and params and params[0].arg in ('self', 'cls'):
            params = params[1:]
        params += [a for a in (args.vararg, args.kwarg) if a is not None]
        bare = [a.arg for a in params if a.annotation is None]
        if bare:
            missing.append(f'{name}: parameter(s) {", ".join(bare)}')
        if fn.returns is None:
            missing.append(f'{name}: return')

    def public(name):
        return not name.startswith('_') or (name.startswith('__') and name.endswith('__'))

    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) and public(node.name):
            check(node, '')
        elif isinstance(node, ast.ClassDef) and not node.name.startswith('_'):
            for item in node.body:
                if isinstance(item, (ast.FunctionDef, ast.AsyncFunctionDef)) \
                        and public(item.name):
                    check(item, f'{node.name}.')
    return missing


def test_the_typed_modules_exist_and_ship_py_typed():
    mods = typed_modules()
    assert len(mods) >= 8 and all(p.is_file() for p in mods), mods
    assert (REPO / 'accel_selfcal' / 'py.typed').is_file()
    assert "'py.typed'" in (REPO / 'setup.py').read_text()


@pytest.mark.parametrize('path', typed_modules(), ids=lambda p: p.name)
def test_every_public_function_is_annotated(path):
    assert unannotated(path) == []


def test_the_check_finds_a_missing_annotation(tmp_path):
    mod = tmp_path / 'm.py'
    mod.write_text('def f(x: int, y) -> int:\n    return x\n\n\ndef _g(x):\n    pass\n\n\n'
                   'class C:\n    def __init__(self, a):\n        pass\n\n'
                   '    def ok(self) -> None:\n        pass\n\n'
                   '    def m(self, *args: int):\n        pass\n')
    assert unannotated(mod) == ['f: parameter(s) y', 'C.__init__: parameter(s) a',
                                'C.__init__: return', 'C.m: return']


@pytest.mark.linter
def test_mypy():
    proc = subprocess.run([sys.executable, '-m', 'mypy', '--config-file',
                           str(REPO / 'setup.cfg'), '--no-error-summary',
                           '--cache-dir', str(REPO / '.mypy_cache')],
                          capture_output=True, text=True, cwd=REPO)
    assert proc.returncode == 0, 'mypy found problems:\n' + proc.stdout + proc.stderr
