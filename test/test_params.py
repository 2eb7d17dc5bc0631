"""ros/params: specs, descriptors, validation and declaration on a node."""
import math

import pytest
import rclpy
from rclpy.parameter import Parameter

from accel_selfcal.ros import params

pytestmark = pytest.mark.ros

SPECS = (
    params.ParamSpec('n', 10, 'a count', min_value=2, max_value=100),
    params.ParamSpec('s', 0.5, 'a ratio', min_value=0.001, max_value=10.0),
    params.ParamSpec('mode', 'a', 'a choice', choices=('a', 'b')),
    params.ParamSpec('flag', True, 'a bool', read_only=True),
    params.ParamSpec('vec', None, 'three doubles', type=Parameter.Type.DOUBLE_ARRAY, length=3,
                     nonzero=True, read_only=True),
)
BY_NAME = {s.name: s for s in SPECS}


@pytest.mark.parametrize('name, value, reason', [
    ('n', 'big', 'integer'), ('n', 3.0, 'integer'), ('n', True, 'integer'),
    ('n', 1, '[2, 100]'), ('n', 101, '[2, 100]'),
    ('s', 1, 'double'), ('s', -0.1, '[0.001'), ('s', math.nan, 'finite'),
    ('s', math.inf, 'finite'), ('mode', 'c', 'one of a, b'), ('mode', 3, 'string'),
    ('flag', 1, 'true or false'), ('vec', [1.0, 2.0], '3 values'),
    ('vec', [1.0, 0.0, 2.0], 'non-zero'), ('vec', [1, 2, 3], 'doubles'),
    ('vec', [1.0, math.nan, 2.0], 'finite'),
])
def test_check_gives_a_reason(name, value, reason):
    got = BY_NAME[name].check(value)
    assert got and reason in got, got


@pytest.mark.parametrize('name, value', [
    ('n', 2), ('n', 100), ('s', 0.001), ('mode', 'b'), ('flag', False),
    ('vec', [1.0, 2.0, 3.0]), ('vec', []),
])
def test_check_accepts_valid(name, value):
    assert BY_NAME[name].check(value) is None


def test_spec_rejects_its_own_bad_default():
    with pytest.raises(ValueError, match='default'):
        params.ParamSpec('n', 0, 'x', min_value=1, max_value=5)
    with pytest.raises(ValueError, match='both ends'):
        params.ParamSpec('n', 3, 'x', min_value=1)
    with pytest.raises(ValueError, match='type'):
        params.ParamSpec('v', None, 'x')


def test_descriptor_carries_range_and_constraints():
    d = BY_NAME['n'].descriptor()
    assert d.integer_range[0].from_value == 2 and d.integer_range[0].to_value == 100
    assert d.description == 'a count' and not d.read_only
    d = BY_NAME['s'].descriptor()
    assert d.floating_point_range[0].to_value == 10.0
    assert 'one of: a, b' in BY_NAME['mode'].descriptor().additional_constraints
    d = BY_NAME['vec'].descriptor()
    assert d.read_only and 'exactly 3' in d.additional_constraints


def test_check_all():
    ok = params.check_all(BY_NAME, [Parameter('n', value=5), Parameter('other', value=1)])
    assert ok.successful
    bad = params.check_all(BY_NAME, [Parameter('n', value=5), Parameter('mode', value='z')])
    assert not bad.successful and 'mode' in bad.reason
    ro = params.check_all(BY_NAME, [Parameter('flag', value=False)])
    assert not ro.successful and 'read-only' in ro.reason


def test_spec_table_lists_every_spec():
    table = params.spec_table(SPECS)
    for spec in SPECS:
        assert f'`{spec.name}`' in table
    assert 'not given' in table


def test_declare_on_a_node(ros_context):
    node = rclpy.create_node('params_test', context=ros_context, parameter_overrides=[
        Parameter('n', value=7), Parameter('vec', value=[1.0, 2.0, 3.0])])
    try:
        values = params.declare(node, SPECS)
        assert values == {'n': 7, 's': 0.5, 'mode': 'a', 'flag': True, 'vec': [1.0, 2.0, 3.0]}
        assert node.describe_parameter('n').integer_range[0].to_value == 100
    finally:
        node.destroy_node()


def test_declare_unset_array_is_none(ros_context):
    node = rclpy.create_node('params_test2', context=ros_context)
    try:
        assert params.declare(node, SPECS)['vec'] is None
        assert params.get_value(node, 'vec') is None
    finally:
        node.destroy_node()


def test_declare_rejects_bad_override(ros_context):
    node = rclpy.create_node('params_test3', context=ros_context, parameter_overrides=[
        Parameter('vec', value=[1.0, 2.0])])
    try:
        with pytest.raises(ValueError, match='3 values'):
            params.declare(node, SPECS)
    finally:
        node.destroy_node()
