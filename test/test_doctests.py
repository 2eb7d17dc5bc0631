"""The examples in the package's docstrings run (doctest), and every module imports cleanly.

Every module of ``accel_selfcal`` is imported (an import must have no side effect: no
node, no port, no file written) and its docstring examples are run, so CI runs the
doctests with the rest of the suite. ``accel_selfcal.__main__`` is the one module whose
import runs the command line (``python -m accel_selfcal``), by design: it is left out.
"""
import doctest
import importlib
import pkgutil

import pytest

import accel_selfcal

MODULES = sorted(m.name for m in pkgutil.walk_packages(accel_selfcal.__path__,
                                                       'accel_selfcal.')
                 if m.name != 'accel_selfcal.__main__')


def test_modules_found():
    assert 'accel_selfcal.core.median' in MODULES and len(MODULES) > 40


@pytest.mark.parametrize('name', MODULES)
def test_module_imports_and_its_examples_pass(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    module = importlib.import_module(name)
    result = doctest.testmod(module, optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE,
                             verbose=False)
    assert result.failed == 0, f'{name}: {result.failed} of {result.attempted} examples failed'
    assert list(tmp_path.iterdir()) == [], f'importing {name} wrote files'
