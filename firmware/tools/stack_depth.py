"""Deepest stack of a call graph from gcc's -fcallgraph-info=su files (.ci, VCG format).

    python stack_depth.py ROOT file.ci [file.ci ...]

Prints the largest sum of frame sizes over the call paths from ROOT (recursion: none in
the firmware; a cycle raises). Calls to functions without a node (libc's memset) count 0.
"""
import re
import sys


def deepest(root, paths):
    """Return (bytes, path) of the deepest call chain from ``root``."""
    size, edges = {}, {}
    for path in paths:
        text = open(path).read()
        for title, label in re.findall(r'node: \{ title: "([^"]+)" label: "([^"]+)"', text):
            m = re.search(r'(\d+) bytes', label)
            size[title.split(':')[-1]] = int(m.group(1)) if m else 0
        for src, dst in re.findall(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"',
                                   text):
            edges.setdefault(src.split(':')[-1], set()).add(dst.split(':')[-1])

    def walk(fn, seen):
        if fn in seen:
            raise ValueError(f'recursion through {fn}')
        best = (0, [])
        for callee in edges.get(fn, ()):
            best = max(best, walk(callee, seen | {fn}))
        return size.get(fn, 0) + best[0], [fn] + best[1]

    return walk(root, frozenset())


if __name__ == '__main__':
    total, chain = deepest(sys.argv[1], sys.argv[2:])
    print(total, ' > '.join(chain))
