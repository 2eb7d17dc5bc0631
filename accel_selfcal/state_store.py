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
"""
import json
import math
import os
import pathlib
import tempfile
import time

from accel_selfcal.core.errors import StateError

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

    def save(self, payload):
        """Write ``payload`` (a JSON-ready dict) atomically.

        Raises
        ------
        StateError
            If the payload is not JSON-ready or holds NaN or infinity.
        OSError
            If the directory cannot be created or written.
        """
        if not isinstance(payload, dict):
            raise StateError(f'payload must be a dict, not {type(payload).__name__}')
        _check_finite(payload)
        envelope = {'format': STATE_FORMAT, 'version': STATE_VERSION,
                    'saved_unix_s': time.time(), 'payload': payload}
        try:
            text = json.dumps(envelope, allow_nan=False, sort_keys=True)
        except (TypeError, ValueError) as exc:
            raise StateError(f'payload is not JSON-ready: {exc}') from None
        directory = self.path.parent
        directory.mkdir(parents=True, exist_ok=True)
        fd, tmp_name = tempfile.mkstemp(prefix=f'.{self.path.name}.', suffix='.tmp',
                                        dir=directory)
        try:
            with os.fdopen(fd, 'w', encoding='utf-8') as handle:
                handle.write(text)
                handle.flush()
                os.fsync(handle.fileno())
            os.replace(tmp_name, self.path)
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
        """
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
        """
        self.last_problem = None
        try:
            return self.read()
        except StateError as exc:
            self.last_problem = f'{exc}; moved aside to {self.quarantine()}'
            return None

    def quarantine(self):
        """Move the file aside to ``<file>.corrupt-<UTC timestamp>``; return the new path.

        Returns None when there was no file to move.
        """
        stamp = time.strftime('%Y%m%dT%H%M%SZ', time.gmtime())
        target = self.path.with_name(f'{self.path.name}.corrupt-{stamp}')
        n = 1
        while target.exists():
            target = self.path.with_name(f'{self.path.name}.corrupt-{stamp}-{n}')
            n += 1
        try:
            os.replace(self.path, target)
        except FileNotFoundError:
            return None
        _fsync_dir(self.path.parent)
        return target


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
