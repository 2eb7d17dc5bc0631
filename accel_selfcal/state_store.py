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
- A symlinked state file is written through (the link's target is replaced, the link
  stays) only when the link is this user's (or root's); the lock file is opened with
  ``O_NOFOLLOW`` and must be this user's regular file; a state file, its lock or a
  symlink owned by another user is refused (:class:`StateUnusable`), never read as this
  node's state nor written through; temporary files are made with ``O_EXCL``
  (``mkstemp``), so nothing planted in a shared folder can redirect a write. The default
  folder is created private (0700).
- The payload names the node it belongs to; :meth:`StateStore.check_owner` refuses a
  file saved by another node (two nodes given one ``state_file``).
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
    """Return the default state file: ``$ROS_HOME/accel_selfcal/<ns>/<node>_state.json``.

    ``ROS_HOME`` defaults to ``~/.ros`` as in ROS 2. Each namespace level of a namespaced
    node name is a folder: ``/robot/accel_calibrator`` is
    ``robot/accel_calibrator_state.json``, so two names never share a file (``/a/b`` and
    ``/a_b`` did when the levels were joined by ``_``; :func:`adopt_legacy`).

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
    parts = [part for part in str(node_name).split('/') if part] or ['calibrator']
    # One folder per namespace level, so the mapping is one to one (/a/b and /a_b differ)
    return _state_root(environ).joinpath(*parts[:-1], f'{parts[-1]}_state.json')


def _state_root(environ):
    env = os.environ if environ is None else environ
    ros_home = env.get('ROS_HOME') or os.path.join(
        env.get('HOME') or os.path.expanduser('~'), '.ros')
    return pathlib.Path(ros_home) / 'accel_selfcal'


def legacy_state_path(node_name, environ=None):
    """Return the default state file of earlier versions: the namespace flattened.

    ``/robot/accel_calibrator`` was ``robot_accel_calibrator_state.json`` (so ``/a/b`` and
    ``/a_b`` shared one file). :func:`adopt_legacy` moves such a file to
    :func:`default_state_path` when its payload names the node.
    """
    stem = '_'.join(part for part in str(node_name).split('/') if part) or 'calibrator'
    return _state_root(environ) / f'{stem}_state.json'


def adopt_legacy(node_name, environ=None):
    """Move the node's pre-0.x default state file to the new default path; return it or None.

    Only when the new file does not exist, the old one differs from it and the old
    payload's ``node`` is ``node_name`` (a flattened name two namespaces shared is moved
    for the one that saved it, never for the other).
    """
    new, old = default_state_path(node_name, environ), legacy_state_path(node_name, environ)
    if new == old or new.exists() or not old.is_file():
        return None
    try:
        payload = StateStore(old).read()
    except StateError:
        return None
    if not payload or payload.get('node') != str(node_name):
        return None
    _private_mkdir(new.parent)
    os.replace(old, new)
    return new


def _private_mkdir(folder):
    """Create ``folder`` (and its parents) with the last levels private (0700)."""
    folder = pathlib.Path(folder)
    missing = []
    while not folder.exists() and folder != folder.parent:
        missing.append(folder)
        folder = folder.parent
    for level in reversed(missing):
        try:
            os.mkdir(level, 0o700)
        except FileExistsError:
            pass


def _trusted_uid(uid):
    return uid in (os.geteuid(), 0)


def _refuse_foreign(path, info, what):
    """Raise StateUnusable when ``info`` (a stat) is not this user's."""
    if info.st_uid != os.geteuid():
        raise StateUnusable(f'{path}: the {what} belongs to uid {info.st_uid}, not this user '
                            f'({os.geteuid()}); it is never read or written through (remove '
                            f'it, or give state_file a folder of your own)')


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
        """Return the file actually written: the path, or a symlink's final target.

        Raises
        ------
        StateUnusable
            When a link on the way belongs to another user (it could point anywhere).
        """
        path, hops = self.path, 0
        while True:
            try:
                info = os.lstat(path)
            except OSError:
                return path
            if not stat.S_ISLNK(info.st_mode):
                return path
            if not _trusted_uid(info.st_uid):
                raise StateUnusable(f'{path} is a symlink of uid {info.st_uid}, not this '
                                    f'user\'s: never followed (remove it)')
            hops += 1
            if hops > 16:
                raise StateUnusable(f'{self.path}: too many levels of symlinks')
            path = pathlib.Path(os.path.join(path.parent, os.readlink(path)))

    def check_kind(self):
        """Raise StateUnusable when the path exists but is not a regular file.

        A device node, a folder or a FIFO is never read, written or moved aside; a path
        under a regular file (``file.txt/state.json``) cannot be created.
        """
        target = self.target
        try:
            info = os.stat(target)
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
        _refuse_foreign(target, info, 'state file')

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
            _private_mkdir(target.parent)
            if not target.parent.is_dir():
                raise FileExistsError(target.parent)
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
            # never through a symlink (one planted in a shared folder would have its
            # target truncated), and only this user's file
            fd = os.open(lock_path, os.O_RDWR | os.O_CREAT | os.O_CLOEXEC | os.O_NOFOLLOW,
                         0o600)
        except OSError as exc:
            if exc.errno == errno.ELOOP:
                raise StateUnusable(f'{lock_path} is a symlink: a lock file is never '
                                    f'followed (remove it)') from None
            return False
        info = os.fstat(fd)
        try:
            if not stat.S_ISREG(info.st_mode):
                raise StateUnusable(f'{lock_path} is not a regular file (remove it)')
            _refuse_foreign(lock_path, info, 'lock file')
        except StateUnusable:
            os.close(fd)
            raise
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
        target = self.target   # this user's symlink is written through, never replaced
        directory = target.parent
        _private_mkdir(directory)
        write_text_atomic(target, text, mode=None)   # the state file stays 0600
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
        target = self.target
        try:
            fd = os.open(target, os.O_RDONLY | os.O_CLOEXEC | os.O_NOFOLLOW)
        except FileNotFoundError:
            return None
        except OSError as exc:
            if exc.errno == errno.ELOOP:   # replaced by a link since check_kind
                raise StateUnusable(f'{target} became a symlink: not read') from None
            raise StateError(f'cannot read {self.path}: {exc}') from None
        try:
            info = os.fstat(fd)
            if not stat.S_ISREG(info.st_mode):
                raise StateUnusable(f'{self.path} is not a regular file')
            _refuse_foreign(target, info, 'state file')
            with os.fdopen(os.dup(fd), 'rb') as handle:
                text = handle.read().decode('utf-8')
        except (OSError, UnicodeDecodeError) as exc:
            raise StateError(f'cannot read {self.path}: {exc}') from None
        finally:
            os.close(fd)
        try:
            envelope = json.loads(text)
        except (ValueError, RecursionError) as exc:   # too deep a nesting: RecursionError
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

    def check_owner(self, payload, node):
        """Raise StateUnusable when ``payload`` was saved by a node other than ``node``.

        The file is left alone (it is the other node's calibration; starting fresh here
        would overwrite it at the first save). A payload without ``node`` passes.
        """
        saved = payload.get('node') if isinstance(payload, dict) else None
        if saved is not None and saved != node:
            self.unlock()
            raise StateUnusable(f'{self.path} holds the calibration of {saved}, not {node}: '
                                f'give each calibrator its own state_file')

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


def write_text_atomic(path, text, mode=0o666):
    """Write ``text`` to ``path`` atomically: a temp file in the same folder, fsync, rename.

    A reader sees the old file or the new one, never a part (result rows, summaries,
    params files; :meth:`StateStore.save` writes the state file through it too).

    The temporary file is created with ``O_EXCL`` (``mkstemp``, mode 0600, then ``mode``
    less the umask; ``mode=None`` keeps 0600, as the state file does): nothing planted in
    a shared folder (a symlink at a guessed name) can redirect the write; ``path``
    itself is replaced, never written through.
    """
    path = pathlib.Path(path)
    fd, tmp = tempfile.mkstemp(prefix=f'.{path.name}.', suffix='.tmp', dir=path.parent)
    try:
        if mode is not None:
            os.fchmod(fd, mode & ~_umask())
        with os.fdopen(fd, 'w', encoding='utf-8') as handle:
            handle.write(text)
            handle.flush()
            os.fsync(handle.fileno())
        os.replace(tmp, path)
    except BaseException:
        try:
            os.unlink(tmp)
        except OSError:
            pass
        raise


def _umask():
    """Return the process's umask without changing it (Linux /proc; else 0o022)."""
    try:
        with open('/proc/self/status') as handle:
            for line in handle:
                if line.startswith('Umask:'):
                    return int(line.split()[1], 8)
    except (OSError, ValueError):
        pass
    return 0o022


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
