"""A fleet: many calibrators (and ZSTAR drivers) in one process, from one YAML file.

``ros2 run accel_selfcal fleet --sensors config/fleet.yaml`` starts, for each sensor the
file lists, a :class:`~accel_selfcal.ros.calibrator_node.CalibratorNode` in the sensor's
namespace (``<ns>/accel/raw`` -> ``<ns>/accel/calibrated``, ``<ns>/accel/active``,
``/<ns>/accel_calibrator`` parameters and services) and, when the sensor has a
``driver`` section, a :class:`~accel_selfcal.ros.driver_node.ZstarDriverNode` beside it.
Every node keeps its own parameters, state file and diagnostics status, exactly as if it
ran alone; adding or removing a sensor in the file and restarting touches no other
sensor's state file.

Executor model (docs/fleet.md): every node joins one rclpy context and one EventsExecutor,
served by the calibrator's own ``spin_once`` loop; each driver keeps its own serial worker
thread. So a message costs what it costs a calibrator alone, and a hundred nodes share
one DDS participant rather than a hundred. The calibrators' diagnostics share one 1 Hz
timer: every calibrator's statuses (the same names and values as alone) go out together
on ``/diagnostics``, :data:`DIAG_NODES_PER_ARRAY` calibrators per DiagnosticArray, rather
than one timer and one array per calibrator.

The file (``config/fleet.yaml`` is an example)::

    fleet:                        # optional: what every sensor gets
      state_dir: ''               # '' = each calibrator's own default
      calibrator:
        params_file: calibrator.yaml     # relative to this file
        parameters: {expected_rate_hz: 20.0}
      driver:
        params_file: zstar_driver.yaml
    sensors:
      - namespace: ward3/bed1
        calibrator:
          parameters: {window_size: 40}
        driver:
          parameters: {port: /dev/ttyACM0}
      - namespace: ward3/bed2       # no driver: accel/raw comes from elsewhere

For each node, later wins: the fleet's params file, the fleet's parameters, the sensor's
params file, the sensor's parameters, then ``--ros-args --params-file``/``-p`` on the
command line (as for a node alone, the command line has the last word). A params file is
a ROS 2 one: its ``/**`` section, then the sections named after the node
(``accel_calibrator``, ``/**/...`` or the full ``/<ns>/accel_calibrator``) apply.
"""
from dataclasses import dataclass, field
import os
from pathlib import Path
import re
import signal
import sys
import threading
import time

import yaml

#: Keys each level of the file may have (anything else is a typo, refused by name).
_TOP_KEYS = {'fleet', 'sensors'}
_FLEET_KEYS = {'state_dir', 'calibrator', 'driver'}
_SENSOR_KEYS = {'namespace', 'calibrator', 'driver', 'enabled'}
_NODE_KEYS = {'params_file', 'parameters'}
_NAME_PART = re.compile(r'^[A-Za-z][A-Za-z0-9_]*$')
CALIBRATOR_NAME = 'accel_calibrator'
DRIVER_NAME = 'zstar_driver'
#: Calibrators whose statuses share one DiagnosticArray of the fleet's diagnostics timer.
DIAG_NODES_PER_ARRAY = 25


class FleetConfigError(ValueError):
    """The fleet file is invalid; the message names the sensor and the key."""


@dataclass
class SensorSpec:
    """One sensor of the fleet: its namespace and the parameters of its nodes."""

    namespace: str
    calibrator: dict = field(default_factory=dict)
    driver: dict = None

    @property
    def calibrator_fqn(self):
        """Return the calibrator's fully qualified node name."""
        return f'{self.namespace}/{CALIBRATOR_NAME}'

    @property
    def driver_fqn(self):
        """Return the driver's fully qualified node name."""
        return f'{self.namespace}/{DRIVER_NAME}'


def normalize_namespace(text):
    """Return ``text`` as an absolute ROS namespace (``ward3/bed1`` -> ``/ward3/bed1``).

    Raises
    ------
    FleetConfigError
        When it is empty or not a valid ROS name.
    """
    parts = [p for p in str(text or '').strip().split('/') if p]
    if not parts:
        raise FleetConfigError('a sensor needs a namespace (each sensor its own)')
    for part in parts:
        if not _NAME_PART.match(part):
            raise FleetConfigError(f'namespace {text!r}: {part!r} is not a valid ROS name '
                                   '(letters, digits, underscores; not starting with a digit)')
    return '/' + '/'.join(parts)


def params_from_file(path, fqn):
    """Return the parameters a ROS 2 params file gives the node ``fqn`` (a flat dict).

    The ``/**`` section first, then ``/**/<name>``, ``<name>``, ``/<name>``, the full name
    without and with its leading slash (later wins); nested keys become dotted names.

    Raises
    ------
    FleetConfigError
        When the file cannot be read or is not a params file.
    """
    try:
        with open(path) as handle:
            doc = yaml.safe_load(handle)
    except (OSError, yaml.YAMLError) as exc:
        raise FleetConfigError(f'params file {path}: {exc}') from None
    if not isinstance(doc, dict):
        raise FleetConfigError(f'params file {path}: not a ROS 2 params file')
    name = fqn.rsplit('/', 1)[-1]
    keys = ['/**', f'/**/{name}', name, f'/{name}', fqn.lstrip('/'), fqn]
    out = {}
    for key in keys:
        section = doc.get(key)
        if section is None:
            continue
        if not isinstance(section, dict) or not isinstance(
                section.get('ros__parameters'), dict):
            raise FleetConfigError(f'params file {path}: section {key!r} has no '
                                   'ros__parameters mapping')
        out.update(_flatten(section['ros__parameters']))
    return out


def _flatten(mapping, prefix=''):
    out = {}
    for key, value in mapping.items():
        if isinstance(value, dict):
            out.update(_flatten(value, f'{prefix}{key}.'))
        else:
            out[f'{prefix}{key}'] = value
    return out


def _node_params(section, where, base_dir, fqn):
    """Return the flat parameters of one ``calibrator``/``driver`` section."""
    if section is None:
        return {}
    if not isinstance(section, dict):
        raise FleetConfigError(f'{where}: expected a mapping with params_file and/or '
                               'parameters')
    unknown = set(section) - _NODE_KEYS
    if unknown:
        raise FleetConfigError(f'{where}: unknown key(s) {", ".join(sorted(unknown))} '
                               f'(allowed: {", ".join(sorted(_NODE_KEYS))})')
    out = {}
    if section.get('params_file'):
        path = Path(os.path.expanduser(str(section['params_file'])))
        if not path.is_absolute():
            path = base_dir / path
        out.update(params_from_file(path, fqn))
    given = section.get('parameters') or {}
    if not isinstance(given, dict):
        raise FleetConfigError(f'{where}.parameters: expected a mapping of name: value')
    out.update(_flatten(given))
    return out


def load_fleet(path):
    """Read and check a fleet file; return ``(state_dir or None, [SensorSpec, ...])``.

    Raises
    ------
    FleetConfigError
        On a missing file, an unknown key, a duplicate namespace, a bad params file or two
        sensors sharing a state file.
    """
    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise FleetConfigError(f'fleet file {path}: {exc}') from None
    if not isinstance(doc, dict) or not isinstance(doc.get('sensors'), list):
        raise FleetConfigError(f'fleet file {path}: needs a "sensors:" list')
    unknown = set(doc) - _TOP_KEYS
    if unknown:
        raise FleetConfigError(f'fleet file {path}: unknown key(s) '
                               f'{", ".join(sorted(unknown))}')
    base_dir = path.resolve().parent
    fleet = doc.get('fleet') or {}
    if not isinstance(fleet, dict) or set(fleet) - _FLEET_KEYS:
        raise FleetConfigError(f'fleet: allowed keys are {", ".join(sorted(_FLEET_KEYS))}')
    state_dir = fleet.get('state_dir') or None
    if state_dir:
        state_dir = Path(os.path.expanduser(str(state_dir)))
        if not state_dir.is_absolute():
            state_dir = base_dir / state_dir
    sensors, seen, state_files = [], set(), {}
    for k, entry in enumerate(doc['sensors']):
        where = f'sensors[{k}]'
        if not isinstance(entry, dict):
            raise FleetConfigError(f'{where}: expected a mapping with a namespace')
        unknown = set(entry) - _SENSOR_KEYS
        if unknown:
            raise FleetConfigError(f'{where}: unknown key(s) {", ".join(sorted(unknown))} '
                                   f'(allowed: {", ".join(sorted(_SENSOR_KEYS))})')
        if entry.get('enabled', True) is False:
            continue
        ns = normalize_namespace(entry.get('namespace'))
        where = f'sensor {ns}'
        if ns in seen:
            raise FleetConfigError(f'{where}: listed twice (each sensor its own namespace)')
        seen.add(ns)
        spec = SensorSpec(ns)
        cal = _node_params(fleet.get('calibrator'), 'fleet.calibrator', base_dir,
                           spec.calibrator_fqn)
        cal.update(_node_params(entry.get('calibrator'), f'{where}: calibrator', base_dir,
                                spec.calibrator_fqn))
        if not cal.get('state_file') and state_dir is not None:
            cal['state_file'] = str(state_dir / f'{ns.strip("/").replace("/", "_")}_'
                                                f'{CALIBRATOR_NAME}_state.json')
        spec.calibrator = cal
        if entry.get('driver') is not None:
            drv = _node_params(fleet.get('driver'), 'fleet.driver', base_dir, spec.driver_fqn)
            drv.update(_node_params(entry['driver'], f'{where}: driver', base_dir,
                                    spec.driver_fqn))
            spec.driver = drv
        key = cal.get('state_file') or f'<default of {spec.calibrator_fqn}>'
        if key in state_files:
            raise FleetConfigError(f'{where}: state_file {key} is also {state_files[key]}\'s')
        state_files[key] = ns
        sensors.append(spec)
    if not sensors:
        raise FleetConfigError(f'fleet file {path}: no sensor enabled')
    return state_dir, sensors


def command_line_params(argv):
    """Return the ``--params-file`` and ``-p`` settings of the ROS arguments in ``argv``.

    A list in command-line order of ``('file', path)`` and ``('param', node or None, name,
    value)`` (``-p name:=value`` is for every node, ``-p node:name:=value`` for the node of
    that name or full name); values are parsed as YAML, as ROS 2 does.
    """
    out = []
    inside = False
    args = list(argv)
    k = 0
    while k < len(args):
        arg = args[k]
        if arg == '--ros-args':
            inside = True
        elif arg == '--':
            inside = False
        elif inside and arg == '--params-file' and k + 1 < len(args):
            out.append(('file', args[k + 1]))
            k += 1
        elif inside and arg in ('-p', '--param') and k + 1 < len(args):
            rule = args[k + 1]
            k += 1
            if ':=' not in rule:
                continue
            target, value = rule.split(':=', 1)
            node, _, name = target.rpartition(':')
            try:
                value = yaml.safe_load(value)
            except yaml.YAMLError:
                pass
            out.append(('param', node or None, name, value))
        k += 1
    return out


def apply_command_line(sensors, argv):
    """Lay the command line's ``--params-file``/``-p`` over each node's parameters.

    So the command line has the last word for a node of a fleet as for a node alone
    (rclpy would otherwise let the fleet file's values win).
    """
    settings = command_line_params(argv)
    for spec in sensors:
        nodes = [(spec.calibrator, spec.calibrator_fqn)]
        if spec.driver is not None:
            nodes.append((spec.driver, spec.driver_fqn))
        for params, fqn in nodes:
            name = fqn.rsplit('/', 1)[-1]
            for setting in settings:
                if setting[0] == 'file':
                    params.update(params_from_file(setting[1], fqn))
                elif setting[1] in (None, name, fqn, fqn.lstrip('/')):
                    params[setting[2]] = setting[3]
    return sensors


def _overrides(params):
    from rclpy.parameter import Parameter
    return [Parameter(name, value=value) for name, value in params.items()]


class Fleet:
    """The nodes of a fleet on one context: create, add to an executor, destroy.

    Parameters
    ----------
    sensors : list of SensorSpec
    context : rclpy.context.Context, optional
        Default: the global context.
    skip_bad : bool
        A sensor whose parameters are refused is logged and left out (the others run);
        False raises instead.
    shared_diagnostics : bool
        True (default): one 1 Hz timer for the fleet publishes every calibrator's statuses
        (:meth:`publish_diagnostics`); False: each calibrator its own timer and arrays.
    """

    def __init__(self, sensors, context=None, skip_bad=True, shared_diagnostics=True):
        from rclpy.exceptions import (InvalidParameterTypeException,
                                      InvalidParameterValueException)
        import rclpy.logging

        from accel_selfcal.ros.calibrator_node import CalibratorNode

        self.calibrators = {}
        self.drivers = {}
        self.failed = {}
        log = rclpy.logging.get_logger('fleet')
        from accel_selfcal.core.errors import StateError
        # StateError: the sensor's state is locked, foreign or unusable, or its name runs
        # elsewhere: that sensor is left out, the others start
        bad = (ValueError, TypeError, InvalidParameterTypeException,
               InvalidParameterValueException, StateError)
        for spec in sensors:
            try:
                if spec.driver is not None:
                    from accel_selfcal.ros.driver_node import ZstarDriverNode
                    self.drivers[spec.namespace] = ZstarDriverNode(
                        namespace=spec.namespace, context=context,
                        parameter_overrides=_overrides(spec.driver))
                self.calibrators[spec.namespace] = CalibratorNode(
                    namespace=spec.namespace, context=context,
                    parameter_overrides=_overrides(spec.calibrator),
                    diagnostics_timer=not shared_diagnostics)
            except bad as exc:
                driver = self.drivers.pop(spec.namespace, None)
                if driver is not None:
                    driver.destroy_node()
                if not skip_bad:
                    self.destroy()
                    raise
                self.failed[spec.namespace] = str(exc)
                why = 'state' if isinstance(exc, StateError) else 'bad parameters'
                log.error(f'sensor {spec.namespace} not started: {why}: {exc}')
        self._log = log
        #: CPU seconds (this thread's) spent in :meth:`publish_diagnostics`, and its calls.
        self.diagnostics_cpu_s = 0.0
        self.diagnostics_calls = 0
        self._pub_diag = None
        if shared_diagnostics and self.calibrators:
            from diagnostic_msgs.msg import DiagnosticArray

            from accel_selfcal.ros import startup
            from accel_selfcal.ros.diagnostics import DIAGNOSTICS_TOPIC
            # On the first calibrator: every node of the fleet is in one participant, and
            # the timer joins whichever executor the nodes are added to.
            host = next(iter(self.calibrators.values()))
            self._pub_diag = host.create_publisher(DiagnosticArray, DIAGNOSTICS_TOPIC, 10)
            startup.wall_timer(host, 1.0, self.publish_diagnostics)
        log.info(f'fleet: {len(self.calibrators)} calibrators, {len(self.drivers)} drivers'
                 + (f'; {len(self.failed)} sensors not started' if self.failed else ''))

    def publish_diagnostics(self):
        """Publish every calibrator's statuses, :data:`DIAG_NODES_PER_ARRAY` per array.

        The fleet's diagnostics timer calls it once a second. The arrays are serialized
        directly (``diagnostics.encode_array``: the message's CDR, without
        building its KeyValue objects). A calibrator whose statuses cannot be built is
        logged (throttled) and left out of this period; the others go out.
        """
        from accel_selfcal.ros.diagnostics import encode_array

        start = time.thread_time()
        nodes = list(self.calibrators.items())
        if not nodes or self._pub_diag is None:
            return
        sec, nanosec = nodes[0][1].get_clock().now().seconds_nanoseconds()
        for first in range(0, len(nodes), DIAG_NODES_PER_ARRAY):
            statuses = []
            for ns, node in nodes[first:first + DIAG_NODES_PER_ARRAY]:
                try:
                    statuses.extend(node.diagnostic_statuses(messages=False))
                except Exception as exc:  # noqa: BLE001 - one node never silences the rest
                    self._log.error(f'diagnostics of {ns} failed: {type(exc).__name__}: '
                                    f'{exc}', throttle_duration_sec=60.0)
            self._pub_diag.publish(encode_array(sec, nanosec, statuses))
        self.diagnostics_calls += 1
        self.diagnostics_cpu_s += time.thread_time() - start

    def nodes(self):
        """Return every node (drivers first, so a sensor's raw source joins first)."""
        return list(self.drivers.values()) + list(self.calibrators.values())

    def add_to(self, executor):
        """Add every node to ``executor``."""
        for node in self.nodes():
            executor.add_node(node)

    def destroy(self):
        """Destroy every node; each calibrator saves its own state on the way."""
        for node in self.nodes():
            node.destroy_node()
        self.calibrators.clear()
        self.drivers.clear()


def build_parser():
    """Return the ``fleet`` command line parser (ROS arguments are taken out before)."""
    import argparse
    parser = argparse.ArgumentParser(
        prog='fleet', description='Many calibrators (and ZSTAR drivers) in one process, '
        'one namespace each, from one YAML file (docs/fleet.md).')
    parser.add_argument('--sensors', required=True, metavar='FLEET.yaml',
                        help='the fleet file: the sensors, their namespaces and parameters')
    parser.add_argument('--check', action='store_true',
                        help='check the file and print each node\'s parameters; start nothing')
    return parser


def main(args=None):
    """Run the fleet until SIGINT/SIGTERM (executable ``fleet``); return the exit status.

    0 on a normal shutdown, 2 when the file is invalid or no sensor could start (the
    reason is printed); a sensor with bad parameters is logged and left out.
    """
    import json

    import rclpy
    from rclpy.executors import ExternalShutdownException
    from rclpy.signals import SignalHandlerOptions
    from rclpy.utilities import remove_ros_args

    from accel_selfcal.ros.calibrator_node import make_executor, spin

    argv = list(sys.argv if args is None else ['fleet'] + list(args))
    options = build_parser().parse_args(remove_ros_args(argv)[1:])
    try:
        _, sensors = load_fleet(options.sensors)
        apply_command_line(sensors, argv)
    except FleetConfigError as exc:
        sys.stderr.write(f'fleet: {exc}\n')
        return 2
    if options.check:
        sys.stdout.write(json.dumps({s.namespace: {'calibrator': s.calibrator,
                                                   'driver': s.driver} for s in sensors},
                                    indent=1, default=str) + '\n')
        return 0
    rclpy.init(args=argv, signal_handler_options=SignalHandlerOptions.NO)
    stop = threading.Event()
    previous = {sig: signal.signal(sig, lambda signum, frame: stop.set())
                for sig in (signal.SIGINT, signal.SIGTERM)}
    fleet = None
    try:
        fleet = Fleet(sensors)
        if not fleet.calibrators:
            sys.stderr.write('fleet: no sensor could start: ' + '; '.join(
                f'{ns}: {why}' for ns, why in fleet.failed.items()) + '\n')
            return 2
        executor = make_executor()
        fleet.add_to(executor)
        spin(executor, stop=stop)
    except ExternalShutdownException:
        pass
    finally:
        if fleet is not None:
            fleet.destroy()
        rclpy.try_shutdown()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
    return 0


if __name__ == '__main__':
    raise SystemExit(main())
