"""Declare ROS parameters from specs: descriptors, ranges, choices and validation.

One :class:`ParamSpec` per parameter says everything a user can know about it (type,
default, description, range or choices, read-only), so the descriptor ``ros2 param
describe`` shows, the validation of a set request and the documentation cannot drift
apart. Reusable by every node of the package.
"""
from dataclasses import dataclass
import math

from rcl_interfaces.msg import (FloatingPointRange, IntegerRange, ParameterDescriptor,
                                SetParametersResult)
from rclpy.exceptions import ParameterUninitializedException
from rclpy.parameter import Parameter

_PY_TYPES = {
    Parameter.Type.BOOL: 'bool',
    Parameter.Type.INTEGER: 'integer',
    Parameter.Type.DOUBLE: 'double',
    Parameter.Type.STRING: 'string',
    Parameter.Type.DOUBLE_ARRAY: 'double array',
    Parameter.Type.INTEGER_ARRAY: 'integer array',
    Parameter.Type.STRING_ARRAY: 'string array',
    Parameter.Type.BOOL_ARRAY: 'bool array',
}


@dataclass(frozen=True)
class ParamSpec:
    """Everything about one parameter.

    Parameters
    ----------
    name : str
        Parameter name.
    default : object
        Default value; None for an optional array that is "not given" unless set
        (then ``type`` must be given).
    description : str
        One line for ``ros2 param describe``.
    type : rclpy.parameter.Parameter.Type, optional
        Inferred from ``default`` when omitted.
    min_value, max_value : float, optional
        Inclusive range of an integer or double (both or neither).
    choices : tuple of str, optional
        Allowed values of a string.
    length : int, optional
        Required length of an array (an empty array always means "not given").
    read_only : bool
        Set at start-up only (params file or ``-p``), refused at runtime.
    nonzero : bool
        Array elements (or the number) must not be zero.
    """

    name: str
    default: object
    description: str
    type: Parameter.Type = None
    min_value: float = None
    max_value: float = None
    choices: tuple = None
    length: int = None
    read_only: bool = False
    nonzero: bool = False

    def __post_init__(self):
        """Infer the type and check the spec itself (a range also covers the default)."""
        if self.type is None:
            if self.default is None:
                raise ValueError(f'{self.name}: give a type when the default is None')
            object.__setattr__(self, 'type', Parameter.Type.from_parameter_value(self.default))
        if (self.min_value is None) != (self.max_value is None):
            raise ValueError(f'{self.name}: give both ends of the range or neither')
        if self.default is not None:
            reason = self.check(self.default)
            if reason:
                raise ValueError(f'{self.name}: default {self.default!r} is invalid: {reason}')

    @property
    def type_name(self):
        """Return the type as users read it (``integer``, ``double array``...)."""
        return _PY_TYPES.get(self.type, self.type.name.lower())

    def descriptor(self):
        """Return the ParameterDescriptor (description, range, read-only, constraints)."""
        desc = ParameterDescriptor(description=self.description, read_only=self.read_only,
                                   type=self.type.value)
        constraints = []
        if self.min_value is not None:
            if self.type == Parameter.Type.INTEGER:
                desc.integer_range = [IntegerRange(from_value=int(self.min_value),
                                                   to_value=int(self.max_value), step=1)]
            elif self.type == Parameter.Type.DOUBLE:
                desc.floating_point_range = [FloatingPointRange(
                    from_value=float(self.min_value), to_value=float(self.max_value),
                    step=0.0)]
            else:
                constraints.append(f'each value in [{self.min_value}, {self.max_value}]')
        if self.choices:
            constraints.append('one of: ' + ', '.join(self.choices))
        if self.length:
            constraints.append(f'empty (not given) or exactly {self.length} values')
        if self.nonzero:
            constraints.append('non-zero')
        if self.read_only:
            constraints.append('read-only: set at start-up')
        desc.additional_constraints = '; '.join(constraints)
        return desc

    def check(self, value):
        """Return why ``value`` is invalid for this parameter, or None when it is valid.

        Checks the type (an integer is not a double, a bool is not an integer), finiteness,
        the range, the choices and the array length.
        """
        numeric = self.type in (Parameter.Type.INTEGER, Parameter.Type.DOUBLE)
        if self.type == Parameter.Type.INTEGER:
            if isinstance(value, bool) or not isinstance(value, int):
                return f'{self.name} must be an integer, got {_describe(value)}'
        elif self.type == Parameter.Type.DOUBLE:
            if isinstance(value, bool) or not isinstance(value, float):
                return (f'{self.name} must be a double (write 1.0, not 1), '
                        f'got {_describe(value)}')
        elif self.type == Parameter.Type.STRING:
            if not isinstance(value, str):
                return f'{self.name} must be a string, got {_describe(value)}'
        elif self.type == Parameter.Type.BOOL:
            if not isinstance(value, bool):
                return f'{self.name} must be true or false, got {_describe(value)}'
        elif self.type == Parameter.Type.DOUBLE_ARRAY:
            values = list(value) if isinstance(value, (list, tuple)) or hasattr(
                value, 'typecode') else None
            if values is None or not all(isinstance(v, float) for v in values):
                return f'{self.name} must be an array of doubles, got {_describe(value)}'
            if values and self.length and len(values) != self.length:
                return (f'{self.name} must have {self.length} values (or none), '
                        f'got {len(values)}')
            for v in values:
                reason = self._check_number(v)
                if reason:
                    return reason
            return None
        if numeric:
            return self._check_number(value)
        if self.choices is not None and value not in self.choices:
            return f'{self.name} must be one of {", ".join(self.choices)}, got {value!r}'
        return None

    def _check_number(self, value):
        if not math.isfinite(value):
            return f'{self.name} must be finite, got {value!r}'
        if self.min_value is not None and not self.min_value <= value <= self.max_value:
            return (f'{self.name} must be in [{self.min_value}, {self.max_value}], '
                    f'got {value!r}')
        if self.nonzero and value == 0:
            return f'{self.name} must be non-zero'
        return None


def _describe(value):
    return f'{type(value).__name__} {value!r}'


def declare(node, specs):
    """Declare every spec on ``node``; return ``{name: value}`` (None where not given).

    Overrides from a params file or ``-p`` are validated by the spec as well as by
    rclpy's descriptor checks.

    Raises
    ------
    ValueError
        If a start-up value is invalid (the reason names the parameter).
    """
    values = {}
    for spec in specs:
        default = spec.type if spec.default is None else spec.default
        node.declare_parameter(spec.name, default, spec.descriptor())
        value = get_value(node, spec.name)
        if value is not None:
            if isinstance(value, (list, tuple)) or hasattr(value, 'typecode'):
                value = [float(v) for v in value] if spec.type == Parameter.Type.DOUBLE_ARRAY \
                    else list(value)
                if not value:
                    value = None
            if value is not None:
                reason = spec.check(value)
                if reason:
                    raise ValueError(reason)
        values[spec.name] = value
    return values


def get_value(node, name):
    """Return a declared parameter's value, or None when it was declared but not set."""
    try:
        return node.get_parameter(name).value
    except ParameterUninitializedException:
        return None


def check_all(specs_by_name, parameters):
    """Validate a set request: return a SetParametersResult (reason on failure).

    Parameters
    ----------
    specs_by_name : dict of str to ParamSpec
        The node's specs.
    parameters : list of rclpy.parameter.Parameter
        What the request asks to set (as an on-set-parameters callback receives them).
    """
    for param in parameters:
        spec = specs_by_name.get(param.name)
        if spec is None:
            continue
        if spec.read_only:
            return SetParametersResult(successful=False,
                                       reason=f'{param.name} is read-only: set it at start-up')
        value = param.value
        if spec.type == Parameter.Type.DOUBLE_ARRAY and value is not None:
            value = list(value)
        reason = spec.check(value)
        if reason:
            return SetParametersResult(successful=False, reason=reason)
    return SetParametersResult(successful=True)


def spec_table(specs):
    """Return a Markdown table of the specs (name, type, default, range, description)."""
    rows = ['| name | type | default | constraints | description |',
            '| --- | --- | --- | --- | --- |']
    for spec in specs:
        desc = spec.descriptor()
        limits = []
        if spec.min_value is not None:
            limits.append(f'[{spec.min_value}, {spec.max_value}]')
        if desc.additional_constraints:
            limits.append(desc.additional_constraints)
        default = 'not given' if spec.default is None else repr(spec.default)
        rows.append(f'| `{spec.name}` | {spec.type_name} | {default} | '
                    f'{"; ".join(limits)} | {spec.description} |')
    return '\n'.join(rows)


def wants_help(args=None):
    """Return whether ``-h``/``--help`` stands among the node's own arguments.

    Only the arguments before ``--ros-args`` count (``args`` None: ``sys.argv[1:]``), so a
    node executable can answer ``--help`` without starting rclpy.
    """
    import sys
    argv = list(sys.argv[1:] if args is None else args)
    if '--ros-args' in argv:
        argv = argv[:argv.index('--ros-args')]
    return any(a in ('-h', '--help') for a in argv)


def help_text(executable, summary, descriptors, defaults):
    """Return a ``--help`` text listing every parameter with default and description.

    Parameters
    ----------
    executable : str
        The ``ros2 run`` executable name.
    summary : str
        One line saying what the node does.
    descriptors : dict of str to ParameterDescriptor
    defaults : dict of str to value
    """
    lines = [f'usage: ros2 run accel_selfcal {executable} [--ros-args -p NAME:=VALUE ... '
             f'| --params-file FILE]', '', summary, '', 'parameters:']
    for name, desc in descriptors.items():
        flags = ' (read-only)' if desc.read_only else ''
        rng = ''
        if desc.floating_point_range:
            r = desc.floating_point_range[0]
            rng = f' [{r.from_value}, {r.to_value}]'
        elif desc.integer_range:
            r = desc.integer_range[0]
            rng = f' [{r.from_value}, {r.to_value}]'
        lines.append(f'  {name} = {defaults.get(name)!r}{rng}{flags}')
        lines.append(f'      {desc.description}')
    return '\n'.join(lines) + '\n'
