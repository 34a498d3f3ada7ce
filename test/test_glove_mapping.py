"""Glove -> hand mapping matrix and joint limits against hand-computed values."""

from __future__ import annotations

import math

import numpy as np
import pytest
from test_glove_helpers import cyberglove, cyberglove_mapping, write_tiny

from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.mapping import HandMapping, JointLimits, MappingRow
from dlr_hand_control.glove.profile import load_profile
from dlr_hand_sim.plant.joints import JOINT_NAMES


def _rows(**special: MappingRow) -> dict[str, MappingRow]:
    rows = {joint: MappingRow(joint, (), (), 0.0) for joint in JOINT_NAMES}
    rows.update(special)
    return rows


def test_sparse_rows_become_the_matrix_by_hand(tmp_path):
    profile = load_profile(write_tiny(tmp_path))  # sensors a, b
    mapping = HandMapping.from_rows(_rows(
        index_mcp=MappingRow('index_mcp', ('a',), (0.5,), 0.1),
        index_pip=MappingRow('index_pip', ('a', 'b'), (0.7, -0.3), 0.0),
        ring_abd=MappingRow('ring_abd', (), (), -0.2),
    ), profile)
    assert mapping.matrix.shape == (12, 2)
    q = mapping.apply(np.array([1.0, 0.4]))
    by_joint = dict(zip(JOINT_NAMES, q, strict=True))
    assert by_joint['index_mcp'] == pytest.approx(0.5 * 1.0 + 0.1)
    assert by_joint['index_pip'] == pytest.approx(0.7 * 1.0 - 0.3 * 0.4)
    assert by_joint['ring_abd'] == pytest.approx(-0.2)
    assert by_joint['thumb_mcp'] == 0.0


def test_cyberglove_fist_maps_to_the_hand_by_hand():
    profile = cyberglove()
    q = dict(zip(JOINT_NAMES, cyberglove_mapping(profile).apply(profile.pose('fist')),
                 strict=True))
    # thumb coupling: thumb_abd = 0.4 * abduction 0.1 + 0.2 * rotation 0.6 - 0.12 = 0.04
    assert q['thumb_abd'] == pytest.approx(0.04)
    # thumb_mcp = 0.8 * mcp 0.8 + 0.3 * rotation 0.6 = 0.82
    assert q['thumb_mcp'] == pytest.approx(0.82)
    # PIP carries the DIP: 0.7 * 1.65 + 0.3 * 1.0 = 1.455 (ring: 0.7 * 1.6 + 0.3 * 0.95)
    assert q['index_pip'] == pytest.approx(1.455)
    assert q['ring_pip'] == pytest.approx(1.405)
    assert q['index_mcp'] == pytest.approx(1.45)
    # the flat hand is the hand's zero
    np.testing.assert_allclose(cyberglove_mapping(profile).apply(profile.pose('flat')), 0.0,
                               atol=1e-12)


@pytest.mark.parametrize(('rows', 'rule'), [
    ({'index_toe': MappingRow('index_toe', (), (), 0.0)}, "'index_toe' is not a hand joint"),
    ({'index_mcp': MappingRow('index_mcp', ('zz',), (1.0,), 0.0)}, "'zz' is not a sensor"),
])
def test_bad_rows_are_rejected_by_name(tmp_path, rows, rule):
    profile = load_profile(write_tiny(tmp_path))
    with pytest.raises(GloveError, match=rule):
        HandMapping.from_rows(_rows(**rows), profile)


def test_missing_joint_and_malformed_rows_are_rejected(tmp_path):
    profile = load_profile(write_tiny(tmp_path))
    rows = _rows()
    del rows['middle_abd']
    with pytest.raises(GloveError, match=r'mapping: no mapping row for hand joint\(s\) middle'):
        HandMapping.from_rows(rows, profile)
    with pytest.raises(GloveError, match='need one weight per sensor'):
        MappingRow('index_mcp', ('a', 'b'), (1.0,))
    with pytest.raises(GloveError, match='listed twice'):
        MappingRow('index_mcp', ('a', 'a'), (1.0, 1.0))
    with pytest.raises(GloveError, match='offset_rad'):
        MappingRow('index_mcp', (), (), math.nan)


def test_joint_limits_by_kind_with_margin():
    limits = JointLimits.from_degrees({'abd': (-30, 30), 'mcp': (-10, 90), 'pip': (-5, 110)},
                                      margin_deg=1.0)
    by_joint = dict(zip(JOINT_NAMES, zip(limits.lower_rad, limits.upper_rad, strict=True),
                        strict=True))
    assert by_joint['index_pip'] == pytest.approx((math.radians(-4), math.radians(109)))
    assert by_joint['thumb_mcp'] == pytest.approx((math.radians(-9), math.radians(89)))
    assert by_joint['ring_abd'] == pytest.approx((math.radians(-29), math.radians(29)))
    clamped = limits.clamp(np.full(12, 3.0))
    np.testing.assert_allclose(clamped, limits.upper_rad)
    with pytest.raises(GloveError, match=r'joint_limits\.pip_deg'):
        JointLimits.from_degrees({'abd': (-30, 30), 'mcp': (-10, 90), 'pip': (5, 5)})
    with pytest.raises(GloveError, match=r'joint_limits\.mcp_deg'):
        JointLimits.from_degrees({'abd': (-30, 30), 'pip': (-5, 110)})
    with pytest.raises(GloveError, match='margin_deg'):
        JointLimits.from_degrees({'abd': (-30, 30), 'mcp': (-10, 90), 'pip': (-5, 110)},
                                 margin_deg=-1.0)
