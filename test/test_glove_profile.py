"""Glove profiles load, and malformed ones are rejected naming file, line and key."""

from __future__ import annotations

import re

import pytest
from test_glove_helpers import (
    CYBERGLOVE,
    PROFILE_DIR,
    TINY_PROFILE,
    bridge_mapping_rows,
    write_tiny,
)

from dlr_hand_control.glove.errors import GloveFileError
from dlr_hand_control.glove.mapping import HandMapping
from dlr_hand_control.glove.profile import (
    REQUIRED_POSES,
    SensorKind,
    load_profile,
    resolve_config_path,
)


def test_cyberglove_profile_has_the_22_sensor_layout():
    profile = load_profile(CYBERGLOVE)
    assert profile.name == 'cyberglove_22'
    assert profile.size == 22
    kinds = [sensor.kind for sensor in profile.sensors]
    assert kinds.count(SensorKind.FLEXION) == 4 * 3 + 2  # 4 fingers x 3 + thumb MCP, IP
    assert kinds.count(SensorKind.ABDUCTION) == 4  # thumb + 3 between fingers
    assert kinds.count(SensorKind.ROTATION) == 1
    assert {'palm_arch', 'wrist_flexion', 'wrist_abduction'} <= set(profile.sensor_names)
    assert set(REQUIRED_POSES) <= set(profile.poses)
    # the profile's defaults are its flat hand
    assert (profile.pose('flat') == profile.defaults).all()
    # its mapping lives in the bridge's params file and covers the 12 joints
    mapping = HandMapping.from_rows(bridge_mapping_rows(), profile)
    ignored = {profile.sensor_names[i] for i in range(profile.size)
               if not mapping.matrix[:, i].any()}
    assert ignored == {'pinky_mcp', 'pinky_pip', 'pinky_dip', 'palm_arch', 'wrist_flexion',
                       'wrist_abduction'}


@pytest.mark.parametrize(('file', 'size'), [('5dt_ultra_14.yaml', 14), ('5dt_ultra_5.yaml', 5)])
def test_5dt_profiles_are_complete_integrations_in_one_file(file, size):
    profile = load_profile(PROFILE_DIR / file)
    assert profile.size == size
    assert profile.mapping_rows is not None
    mapping = HandMapping.from_rows(profile.mapping_rows, profile)
    assert mapping.matrix.shape == (12, size)
    # the flat hand maps to the hand's zero (within the mapping's offsets' rounding)
    assert abs(mapping.apply(profile.pose('flat'))).max() < 0.01


def test_relative_paths_resolve_against_the_source_tree(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    path = resolve_config_path('config/glove_profiles/cyberglove_22.yaml')
    assert path.is_absolute() and path.exists()
    assert resolve_config_path('nope.yaml').name == 'nope.yaml'


def _swap(old: str, new: str) -> str:
    assert old in TINY_PROFILE, old
    return TINY_PROFILE.replace(old, new, 1)


BAD_PROFILES = [
    ('duplicate sensor', _swap('{name: b,', '{name: a,'), 5, 'duplicate sensor name'),
    ('reversed range', _swap('[-1.0, 2.0]', '[2.0, -1.0]'), 4, 'range'),
    ('default outside range', _swap('[-1.0, 2.0], default: 0.0', '[-1.0, 2.0], default: 3.0'),
     4, 'default 3.0: must lie inside range'),
    ('unknown kind', _swap('kind: flexion', 'kind: bend'), 4, "'bend' is not one of"),
    ('bad finger', _swap('finger: index, range: [-1.0', 'finger: toe, range: [-1.0'), 4,
     "finger 'toe'"),
    ('range not numbers', _swap('[-1.0, 2.0]', "['low', 2.0]"), 4, 'must be a number'),
    ('missing pose', _swap('    point: {values: {a: 0.0}}\n', ''), 6,
     'missing required pose(s) point'),
    ('pose value out of range', _swap('fist: {values: {a: 1.5}}', 'fist: {values: {a: 2.5}}'),
     8, 'outside the sensor range'),
    ('pose names unknown sensor', _swap('fist: {values: {a: 1.5}}', 'fist: {values: {z: 1.5}}'),
     8, "'z' is not a sensor"),
    ('unknown key', TINY_PROFILE + '  colour: red\n', 13, 'unknown key'),
    ('duplicate key', _swap('  name: tiny\n', '  name: tiny\n  name: other\n'), 3,
     'duplicate key'),
    ('bad yaml', _swap('  sensors:\n', '  sensors: [\n'), 4, 'invalid YAML'),
    ('mapping unknown sensor', TINY_PROFILE + '  mapping:\n    index_mcp: {sensors: [z], '
     'weights: [1.0]}\n', 14, "'z' is not a sensor"),
    ('mapping misses joints', TINY_PROFILE + '  mapping:\n    index_mcp: {sensors: [a], '
     'weights: [1.0]}\n', 13, 'no mapping row for hand joint(s) thumb_abd'),
    ('mapping weight count', TINY_PROFILE + '  mapping:\n    index_mcp: {sensors: [a, b], '
     'weights: [1.0]}\n', 14, 'need one weight per sensor'),
    ('not a profile', 'something: else\n', 1, "missing required key 'glove_profile'"),
]


@pytest.mark.parametrize(('case', 'text', 'line', 'rule'), BAD_PROFILES,
                         ids=[case[0] for case in BAD_PROFILES])
def test_bad_profiles_are_rejected_naming_file_line_and_rule(tmp_path, case, text, line, rule):
    path = write_tiny(tmp_path, text)
    with pytest.raises(GloveFileError) as info:
        load_profile(path)
    message = str(info.value)
    assert message.startswith(f'{path}:{line}:'), message
    assert rule in message, message


def test_missing_profile_file_names_it(tmp_path):
    with pytest.raises(GloveFileError, match=re.escape(f'{tmp_path / "x.yaml"}: cannot read')):
        load_profile(tmp_path / 'x.yaml')
