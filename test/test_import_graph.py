"""No import circles in the package: its module graph (every import, also lazy) is acyclic."""
import ast
import pathlib

import pytest

PACKAGE = pathlib.Path(__file__).resolve().parents[1] / 'accel_selfcal'


def module_files(package):
    """Return ``{dotted module name: path}`` of every module under ``package``."""
    mods = {}
    for path in sorted(package.rglob('*.py')):
        parts = list(path.relative_to(package.parent).with_suffix('').parts)
        if parts[-1] == '__init__':
            parts = parts[:-1]
        mods['.'.join(parts)] = path
    return mods


def import_graph(package):
    """Return ``{module: set of the package's modules it imports}``.

    Every ``import`` statement counts, at module level or inside a function (a lazy import
    that closes a circle still makes two modules one concept). ``from pkg import name``
    counts as an import of ``pkg.name`` when that is a module, else of ``pkg``; a module's
    own parent packages are not edges (Python imports them first, whoever asks).
    """
    mods = module_files(package)

    def owner(name):
        while name and name not in mods:
            name = name.rpartition('.')[0]
        return name or None

    graph = {}
    for name, path in mods.items():
        pkg = name if path.name == '__init__.py' else name.rpartition('.')[0]
        deps = set()
        for node in ast.walk(ast.parse(path.read_text(encoding='utf-8'))):
            if isinstance(node, ast.Import):
                deps.update(owner(alias.name) for alias in node.names)
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ''
                if node.level:
                    head = pkg.split('.')[:len(pkg.split('.')) - node.level + 1]
                    base = '.'.join(head + ([node.module] if node.module else []))
                for alias in node.names:
                    full = f'{base}.{alias.name}'
                    deps.add(full if full in mods else owner(base))
        deps.discard(None)
        deps.discard(name)
        graph[name] = deps
    return graph


def circles(graph):
    """Return the strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                found.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_the_package_has_no_import_circle():
    graph = import_graph(PACKAGE)
    assert 'accel_selfcal.core.detector' in graph
    assert 'accel_selfcal.core.windows' in graph['accel_selfcal.core.detector']
    assert circles(graph) == []


@pytest.mark.parametrize('sources, expected', [
    # the two circles this test was written against (issue 29), and a lazy import
    ({'core/__init__.py': '', 'core/kernels.py': 'def f():\n    from . import _k\n',
      'core/_k.py': 'from pkg.core.kernels import lanes_for\n'},
     [['pkg.core._k', 'pkg.core.kernels']]),
    ({'core/__init__.py': '', 'core/detector.py': 'def g():\n    import pkg.core.windows\n',
      'core/windows.py': 'from pkg.core.detector import _verdicts\n',
      'core/deviation.py': ''},
     [['pkg.core.detector', 'pkg.core.windows']]),
    ({'core/__init__.py': 'from pkg.core.a import x\n', 'core/a.py': 'from pkg.core import b\n',
      'core/b.py': 'import numpy\n'}, []),
])
def test_circles_are_found_in_a_small_package(tmp_path, sources, expected):
    pkg = tmp_path / 'pkg'
    pkg.mkdir()
    (pkg / '__init__.py').write_text('')
    for rel, text in sources.items():
        (pkg / rel).parent.mkdir(parents=True, exist_ok=True)
        (pkg / rel).write_text(text)
    assert circles(import_graph(pkg)) == expected
