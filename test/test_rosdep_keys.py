"""Every dependency key in package.xml resolves with rosdep on Ubuntu Noble (Jazzy).

Checked offline against a snapshot of rosdistro's key lists in test/data/rosdep/: a key
resolves when it is a ROS package released in Jazzy, or a top-level key of base.yaml or
python.yaml with an installer for Ubuntu (apt packages or a pip package) that is not
null for noble. ``rosdep install --from-paths src --ignore-src -r`` reports exactly the
keys this test would reject.
"""
import functools
import pathlib
import xml.etree.ElementTree as ET

import pytest
import yaml

REPO = pathlib.Path(__file__).resolve().parents[1]
ROSDEP = REPO / 'test' / 'data' / 'rosdep'
DEPEND_TAGS = ('depend', 'build_depend', 'buildtool_depend', 'build_export_depend',
               'exec_depend', 'test_depend', 'doc_depend')


def _keys():
    root = ET.parse(REPO / 'package.xml').getroot()
    return sorted({(e.tag, e.text.strip()) for tag in DEPEND_TAGS for e in root.iter(tag)})


@functools.lru_cache(maxsize=None)
def _load(name):
    # libyaml's safe loader where PyYAML has it: the same objects, 4-12x faster on these
    # 200-400 kB lists (about 4 s in pure Python for the three)
    with open(ROSDEP / name, encoding='utf-8') as fh:
        return yaml.load(fh, Loader=getattr(yaml, 'CSafeLoader', yaml.SafeLoader))


@functools.lru_cache(maxsize=None)
def _jazzy_packages():
    out = set()
    for repo, entry in _load('jazzy-distribution.yaml')['repositories'].items():
        release = (entry or {}).get('release')
        if release:
            out.update(release.get('packages') or [repo])
    return frozenset(out)


def _ubuntu_noble(rule):
    """Return the install rule a rosdep rule gives on Ubuntu Noble (None when none)."""
    ubuntu = rule.get('ubuntu') if isinstance(rule, dict) else None
    if isinstance(ubuntu, dict) and not {'pip', 'apt', 'source'} & set(ubuntu):
        ubuntu = ubuntu.get('noble', ubuntu.get('*'))
    return ubuntu


def resolves(key):
    """Return where ``key`` resolves ('jazzy', 'base.yaml', 'python.yaml') or None."""
    if key in _jazzy_packages():
        return 'jazzy'
    for name in ('base.yaml', 'python.yaml'):
        rules = _load(name)
        if key in rules and _ubuntu_noble(rules[key]):
            return name
    return None


def test_the_snapshot_is_there_and_knows_common_keys():
    assert (ROSDEP / 'LICENSE').is_file()
    assert resolves('rclpy') == 'jazzy'
    assert resolves('python3-numpy') == 'python.yaml'
    # the keys the issue found broken do not resolve: the check can fail
    for bad in ('python3-mcap-pip', 'ament_python', 'python3-pydocstyle'):
        assert resolves(bad) is None, bad


@pytest.mark.parametrize('tag, key', _keys(), ids=lambda v: str(v))
def test_package_xml_key_resolves(tag, key):
    assert resolves(key), (f'<{tag}>{key}</{tag}> in package.xml is not a rosdep key '
                           'for Jazzy on Ubuntu Noble')


def test_pip_keys_bring_the_packages_requirements_txt_pins():
    """The pip-installed keys install what the pip route pins (rosbags; mcap by dependency)."""
    pins = {line.split('==')[0].split('[')[0].strip().lower()
            for line in (REPO / 'requirements.txt').read_text().splitlines()
            if line.strip() and not line.startswith('#')}
    python = _load('python.yaml')
    pip_keys = {key for _, key in _keys()
                if isinstance(_ubuntu_noble(python.get(key, {})), dict)
                and 'pip' in _ubuntu_noble(python[key])}
    packages = {p for k in pip_keys for p in _ubuntu_noble(python[k])['pip']['packages']}
    assert 'rosbags' in packages and 'rosbags' in pins
    assert 'mcap-ros2-support' in packages and 'mcap' in pins
