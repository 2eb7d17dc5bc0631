"""Where the package's installed data is: the share directory and the bundled bags.

The bags, params files and launch files go to ``share/accel_selfcal/`` (setup.py's
data_files). That directory sits beside the Python packages' prefix in every layout this
package is installed in, and is found, in this order:

1. the ament index (``ament_index_python``, where importable: a sourced colcon
   workspace or /opt/ros install);
2. ``<prefix>/share/accel_selfcal`` for each directory above this module (a pip install
   into a venv, ``--user``, a colcon ``install/accel_selfcal``), then ``sys.prefix``;
3. the clone itself (``bags/`` beside ``accel_selfcal/``: an editable install or a
   checkout on ``PYTHONPATH``).
"""
import os
from pathlib import Path
import sys

PACKAGE = 'accel_selfcal'


def _ament_share():
    try:
        from ament_index_python.packages import get_package_share_directory
        return Path(get_package_share_directory(PACKAGE))
    except Exception:  # noqa: BLE001  not importable, or not in the index: look elsewhere
        return None


def share_candidates():
    """Return the directories, best first, that may hold ``share/accel_selfcal``'s data."""
    here = Path(__file__).resolve().parent
    out = []
    ament = _ament_share()
    if ament is not None:
        out.append(ament)
    for prefix in (*here.parents, Path(sys.prefix)):
        out.append(prefix / 'share' / PACKAGE)
    clone = here.parent
    if (clone / 'package.xml').is_file():
        out.append(clone)
    return list(dict.fromkeys(out))


def bundled_bag(name):
    """Return the path of the bundled bag ``name`` (a folder with metadata.yaml), or None.

    ``ACCEL_SELFCAL_BAGS`` (a directory) is looked in first when set.
    """
    roots = [Path(os.environ['ACCEL_SELFCAL_BAGS'])] if os.environ.get('ACCEL_SELFCAL_BAGS') \
        else []
    roots += [d / 'bags' for d in share_candidates()]
    for root in roots:
        path = root / name
        if (path / 'metadata.yaml').is_file():
            return path
    return None


#: The Fast DDS profile that binds DDS to 127.0.0.1 (config/dds/, docs/interfaces.md).
DDS_PROFILE = Path('config') / 'dds' / 'fastdds_loopback.xml'


def dds_profile():
    """Return the path of the loopback Fast DDS profile (config/dds/), or None."""
    for root in share_candidates():
        path = root / DDS_PROFILE
        if path.is_file():
            return path
    return None


def use_loopback_profile(environ=None):
    """Point FASTRTPS_DEFAULT_PROFILES_FILE at :func:`dds_profile` unless it is set.

    Call before the first DDS participant exists (``rclpy.init``). A value already set,
    the empty string included (no profile: DDS on every interface), is left as it is.
    Returns the profile in force, or None.
    """
    environ = os.environ if environ is None else environ
    if 'FASTRTPS_DEFAULT_PROFILES_FILE' not in environ:
        path = dds_profile()
        if path is not None:
            environ['FASTRTPS_DEFAULT_PROFILES_FILE'] = str(path)
    return environ.get('FASTRTPS_DEFAULT_PROFILES_FILE') or None
