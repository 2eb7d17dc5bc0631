"""Atomic save and load of the calibrator's state, as one JSON file (no rclpy here).

The file is an envelope around whatever the caller hands over (the calibrator puts the
core pipeline's ``get_state()`` in it, accumulators included, so a restart resumes the
same calibration)::

    {"format": "accel_selfcal/calibrator_state", "version": 1,
     "saved_unix_s": 1765700000.0, "payload": {...}}

Saving writes a temporary file in the same directory, fsyncs it, renames it over the old
file and fsyncs the directory, so a crash at any moment leaves either the old or the new
file, never a torn one. A file that cannot be read back (bad JSON, another format, a
newer version, or a payload the caller rejects) is moved aside to
``<file>.corrupt-<UTC timestamp>`` so the node can start fresh without destroying
evidence.

Sharing and odd paths (docs/faults.md):

- :meth:`StateStore.lock` takes an exclusive ``flock`` on ``<file>.lock`` for the life of
  the process, so a second calibrator given the same file refuses to start
  (:class:`StateLocked`) instead of overwriting the first one's state; under the lock,
  temporary files a killed save left (``.<file>.*.tmp``) are removed.
- A symlinked state file is written through: the link's target is replaced, the link
  stays.
- A path that exists but is not a regular file (a device node, a folder, a FIFO) is
  refused and left alone, never renamed; so is a state file that cannot be used and
  cannot be moved aside (:class:`StateUnusable`, the caller's start-up error).
"""
import errno
import fcntl
import json
import math
import os
import pathlib
import stat
import tempfile
import time

from accel_selfcal.core.errors import StateError


class StateUnusable(StateError):
    """The state path cannot be used at all: not a regular file, or unusable and unmovable."""


class StateLocked(StateError):
    """Another process holds the state file's lock (two calibrators, one state file)."""


#: The envelope's ``format`` tag.
STATE_FORMAT = 'accel_selfcal/calibrator_state'

#: The envelope version this module writes and reads.
STATE_VERSION = 1


def default_state_path(node_name, environ=None):
    """Return the default state file: ``$ROS_HOME/accel_selfcal/<node>_state.json``.

    ``ROS_HOME`` defaults to ``~/.ros`` as in ROS 2. A namespaced node name
    (``/robot/accel_calibrator``) is flattened to ``robot_accel_calibrator``.

    Parameters
    ----------
    node_name : str
        The node's (fully qualified or plain) name.
    environ : mapping, optional
        Environment to read ``ROS_HOME`` and ``HOME`` from; ``os.environ`` by default.

    Returns
    -------
    pathlib.Path
        The path (not created).
    """
    env = os.environ if environ is None else environ
    ros_home = env.get('ROS_HOME') or os.path.join(
        env.get('HOME') or os.path.expanduser('~'), '.ros')
    stem = '_'.join(part for part in str(node_name).split('/') if part) or 'calibrator'
    return pathlib.Path(ros_home) / 'accel_selfcal' / f'{stem}_state.json'


def _check_finite(value, where='payload'):
    """Raise StateError if a (nested) payload holds a NaN or infinity."""
    if isinstance(value, float):
        if not math.isfinite(value):
            raise StateError(f'{where} holds a non-finite number')
    elif isinstance(value, dict):
        for key, item in value.items():
            _check_finite(item, f'{where}.{key}')
    elif isinstance(value, (list, tuple)):
        for item in value:
            _check_finite(item, where)


class StateStore:
    """One state file: atomic :meth:`save`, tolerant :meth:`load`, :meth:`quarantine`.

    Parameters
    ----------
    path : str or os.PathLike
        The state file. Its directory is created on the first save.

    Examples
    --------
    >>> import tempfile, pathlib
    >>> store = StateStore(pathlib.Path(tempfile.mkdtemp()) / 'state.json')
    >>> store.load() is None
    True
    >>> store.save({'n': 3})
    >>> store.load()
    {'n': 3}
    """

    def __init__(self, path):
        self.path = pathlib.Path(path)
        #: Why the last :meth:`load` found no usable state (None when it did, or no file).
        self.last_problem = None
        #: Stale temporary files removed by :meth:`lock`.
        self.removed_tmp = []
        self._lock_fd = None

    @property
    def target(self):
        """Return the file actually written: the path, or a symlink's final target."""
        if self.path.is_symlink():
            return pathlib.Path(os.path.realpath(self.path))
        return self.path

    def check_kind(self):
        """Raise StateUnusable when the path exists but is not a regular file.

        A device node, a folder or a FIFO is never read, written or moved aside; a path
        under a regular file (``file.txt/state.json``) cannot be created.
        """
        try:
            info = os.stat(self.path)
        except FileNotFoundError:
            return
        except NotADirectoryError:
            raise StateUnusable(f'{self.path}: a parent of the state file is not a '
                                f'folder') from None
        except OSError as exc:
            raise StateUnusable(f'{self.path}: {exc.strerror or exc}') from None
        if not stat.S_ISREG(info.st_mode):
            kind = 'a folder' if stat.S_ISDIR(info.st_mode) else 'not a regular file'
            raise StateUnusable(f'{self.path} is {kind} (a device node, folder or FIFO is '
                                f'never used or moved aside); give state_file a file path')

    # -- the lock ------------------------------------------------------------------------
    def lock(self):
        """Lock the state file for this process; return True, or False when it cannot be.

        The lock is an exclusive, non-blocking ``flock`` on ``<target>.lock`` (held until
        :meth:`unlock` or the process ends, so ``kill -9`` frees it). Under it, temporary
        files of interrupted saves are removed (listed in :attr:`removed_tmp`).

        Returns
        -------
        bool
            False when no lock file can be made (a read-only folder: saves fail too, so
            nobody can overwrite anything; the caller should warn).

        Raises
        ------
        StateLocked
            When another process holds the lock.
        StateUnusable
            When the path is not a regular file or its folder cannot exist.
        """
        self.check_kind()
        target = self.target
        try:
            target.parent.mkdir(parents=True, exist_ok=True)
        except FileExistsError:
            raise StateUnusable(f'{target.parent} exists and is not a folder') from None
        except NotADirectoryError:
            raise StateUnusable(f'{target}: a parent of the state file is not a '
                                f'folder') from None
        except OSError as exc:
            if exc.errno in (errno.EACCES, errno.EROFS, errno.EPERM):
                return False
            raise StateUnusable(f'cannot create {target.parent}: {exc}') from None
        lock_path = target.with_name(target.name + '.lock')
        try:
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC, 0o644)
        except OSError:
            return False
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except OSError as exc:
            holder = ''
            try:
                holder = os.pread(fd, 64, 0).decode('ascii', 'replace').strip()
            except OSError:
                pass
            os.close(fd)
            if exc.errno in (errno.EWOULDBLOCK, errno.EAGAIN, errno.EACCES):
                raise StateLocked(
                    f'{target} is in use by another calibrator'
                    + (f' (pid {holder})' if holder else '')
                    + '; give each calibrator its own state_file') from None
            return False
        try:
            os.ftruncate(fd, 0)
            os.pwrite(fd, f'{os.getpid()}\n'.encode('ascii'), 0)
        except OSError:
            pass
        self._lock_fd = fd
        self.removed_tmp = self._remove_stale_tmp(target)
        return True

    def unlock(self):
        """Release the lock (the lock file stays: removing it would race a new locker)."""
        fd, self._lock_fd = self._lock_fd, None
        if fd is not None:
            os.close(fd)

    @property
    def locked(self):
        """Return True while this store holds the lock."""
        return self._lock_fd is not None

    @staticmethod
    def _remove_stale_tmp(target):
        prefix, removed = f'.{target.name}.', []
        try:
            names = os.listdir(target.parent)
        except OSError:
            return removed
        for name in names:
            if name.startswith(prefix) and name.endswith('.tmp'):
                try:
                    os.unlink(target.parent / name)
                    removed.append(name)
                except OSError:
                    pass
        return removed

    def save(self, payload):
        """Write ``payload`` (a JSON-ready dict) atomically.

        Raises
        ------
        StateError
            If the payload is not JSON-ready or holds NaN or infinity, or the path is
            not a regular file (StateUnusable).
        OSError
            If the directory cannot be created or written.
        """
        self.check_kind()
        if not isinstance(payload, dict):
            raise StateError(f'payload must be a dict, not {type(payload).__name__}')
        _check_finite(payload)
        envelope = {'format': STATE_FORMAT, 'version': STATE_VERSION,
                    'saved_unix_s': time.time(), 'payload': payload}
        try:
            text = json.dumps(envelope, allow_nan=False, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise StateError(f'payload is not JSON-ready: {exc}') from None
        target = self.target   # a symlink is written through, never replaced
        directory = target.parent
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f'.{target.name}.', suffix='.tmp',
                                        dir=directory)
        try:
            with os.fdopen(fd, 'w', encoding='utf-8') as handle:
                handle.write(text)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp_name, target)
        except BaseException:
            try:
                os.unlink(tmp_name)
            except OSError:
                pass
            raise
        _fsync_dir(directory)

    def read(self):
        """Return the stored payload, or None when there is no file.

        Raises
        ------
        StateError
            If the file exists but is unreadable, not this format, or another version.
        StateUnusable
            If the path is not a regular file (nothing is read from a device node).
        """
        self.check_kind()
        try:
            text = self.path.read_text(encoding='utf-8')
        except FileNotFoundError:
            return None
        except (OSError, UnicodeDecodeError) as exc:
            raise StateError(f'cannot read {self.path}: {exc}') from None
        try:
            envelope = json.loads(text)
        except ValueError as exc:
            raise StateError(f'{self.path} is not valid JSON: {exc}') from None
        if not isinstance(envelope, dict) or envelope.get('format') != STATE_FORMAT:
            raise StateError(f'{self.path} is not an accel_selfcal calibrator state')
        if envelope.get('version') != STATE_VERSION:
            raise StateError(f'{self.path} has state version {envelope.get("version")!r}, '
                             f'this build reads version {STATE_VERSION}')
        payload = envelope.get('payload')
        if not isinstance(payload, dict):
            raise StateError(f'{self.path} has no payload')
        return payload

    def load(self):
        """Return the stored payload; None when absent or (after quarantine) unreadable.

        An unreadable file is moved aside with :meth:`quarantine`; the reason is kept in
        :attr:`last_problem` for the caller to log.

        Raises
        ------
        StateUnusable
            When the path is not a regular file, or the file is unusable and cannot be
            moved aside (its folder not writable): starting fresh would be overwritten
            by nothing and silently lose the calibration, so the caller should refuse.
        """
        self.last_problem = None
        try:
            return self.read()
        except StateUnusable:
            raise
        except StateError as exc:
            self.last_problem = f'{exc}; moved aside to {self.quarantine(str(exc))}'
            return None

    def quarantine(self, reason='unusable'):
        """Move the file aside to ``<file>.corrupt-<UTC timestamp>``; return the new path.

        A symlink's target is moved (the link stays and the next save recreates the
        target). Returns None when there was no file to move.

        Raises
        ------
        StateUnusable
            When the path is not a regular file, or the file cannot be moved (``reason``
            is named in the message).
        """
        self.check_kind()
        source = self.target
        stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
        moved = source.with_name(f'{source.name}.corrupt-{stamp}')
        n = 1
        while moved.exists():
            moved = source.with_name(f'{source.name}.corrupt-{stamp}-{n}')
            n += 1
        try:
            os.replace(source, moved)
        except FileNotFoundError:
            return None
        except OSError as exc:
            raise StateUnusable(f'state file {self.path} is unusable ({reason}) and cannot '
                                f'be moved aside: {exc.strerror or exc}') from None
        _fsync_dir(source.parent)
        return moved


def write_text_atomic(path, text):
    """Write ``text`` to ``path`` atomically: a temp file in the same folder, fsync, rename.

    A reader sees the old file or the new one, never a part (result rows, summaries,
    params files; the state file itself goes through :class:`StateStore`).
    """
    path = pathlib.Path(path)
    tmp = path.with_name(f'.{path.name}.tmp{os.getpid()}')
    with open(tmp, 'w') as handle:
        handle.write(text)
        handle.flush()
        os.fsync(handle.fileno())
    os.replace(tmp, path)


def _fsync_dir(directory):
    """Flush a directory entry to disk (best effort where the OS does not allow it)."""
    try:
        fd = os.open(directory, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)
