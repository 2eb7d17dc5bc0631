"""One host, one node per fully qualified name and ROS domain (no rclpy here).

Two processes (two fleets, a fleet and a standalone calibrator) given the same namespace
would both subscribe to its ``accel/raw`` and both publish ``accel/calibrated`` and
``accel/active``: every sample twice, two activity streams interleaved. Separate state
folders hide it from the state-file lock, and the ROS graph tells it only after discovery
(and ``rclpy`` only warns). So a calibrator claims its name first: it binds a Linux
abstract Unix socket named after the domain and the name. The kernel allows one binder
per name on the host (per network namespace), frees it when the process dies (``kill
-9`` included), and there is no file a symlink or another user could redirect.

Where abstract sockets do not exist (not Linux) the claim is skipped.
"""
import errno
import hashlib
import socket
import struct
import sys

from accel_selfcal.core.errors import StateError


class NameInUse(StateError):
    """Another process on this host already runs a node of this name on this domain."""


def claim_name(kind, fq_name, domain_id):
    """Claim ``fq_name`` on ``domain_id`` for this process; return the claim (close it).

    Parameters
    ----------
    kind : str
        What is claimed (``calibrator``): two kinds never collide.
    fq_name : str
        The node's fully qualified name (``/robot/accel_calibrator``).
    domain_id : int
        The ROS domain: the same name on two domains is two sensors.

    Returns
    -------
    socket.socket or None
        The bound socket: hold it while the node runs; ``close()`` releases the name
        (None where there is no abstract namespace).

    Raises
    ------
    NameInUse
        When another process holds the name (its pid in the message when it said).
    """
    if not sys.platform.startswith('linux'):
        return None
    key = f'{kind}\0{int(domain_id)}\0{fq_name}'
    digest = hashlib.sha256(key.encode('utf-8')).hexdigest()[:32]
    address = f'\0accel_selfcal/{digest}'
    sock = socket.socket(socket.AF_UNIX, socket.SOCK_STREAM | socket.SOCK_CLOEXEC)
    try:
        sock.bind(address)
    except OSError as exc:
        sock.close()
        if exc.errno != errno.EADDRINUSE:
            return None   # no abstract namespace here: nothing to claim with
        holder = _ask_holder(address)
        raise NameInUse(f'{fq_name} already runs on ROS domain {domain_id} on this host'
                        + (f' (pid {holder})' if holder else '')
                        + ': two nodes of one name would publish every sample twice; '
                          'stop the other one or give this one another namespace') from None
    sock.listen(1)   # a rival's connect reads our pid (SO_PEERCRED), nothing is accepted
    return sock


def _ask_holder(address):
    """Return the pid of the process that holds ``address`` as text, or ''."""
    try:
        with socket.socket(socket.AF_UNIX, socket.SOCK_STREAM) as probe:
            probe.settimeout(0.2)
            probe.connect(address)
            cred = probe.getsockopt(socket.SOL_SOCKET, socket.SO_PEERCRED,
                                    struct.calcsize('3i'))
            return str(struct.unpack('3i', cred)[0])
    except OSError:
        return ''
