"""What a bench reads of a process and of the machine: resident memory and the load average.

Also ``log``: a line printed at once (a long bench's progress shows while it runs, and in
the order it happened when its output is a pipe).
"""
import os


def rss_bytes(pid='self'):
    """Return the resident set size in bytes of process ``pid`` (this one by default)."""
    with open(f'/proc/{pid}/statm') as handle:
        return int(handle.read().split()[1]) * os.sysconf('SC_PAGE_SIZE')


def loadavg():
    """Return the machine's 1, 5 and 15 minute load averages (a list of three floats)."""
    try:
        with open('/proc/loadavg') as handle:
            return [float(v) for v in handle.read().split()[:3]]
    except OSError:
        return list(os.getloadavg())


def log(*args):
    """Print ``args`` as ``print`` does, flushed."""
    print(*args, flush=True)
