"""Message plumbing of the controller node (names, references, samples, controller state)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from dlr_hand_control.controller_state import FIELDS, decode_state, pack_state, state_names
from dlr_hand_control.joint_io import (
    NameIndex,
    ReferenceUpdate,
    Rejected,
    Rejection,
    gather_state,
    joint_limits_rad,
    parse_reference,
)

INDEX_JOINTS = ('index_abd', 'index_mcp', 'index_pip')


def _parse(names, positions, velocities=(), accelerations=(), efforts=(), duration_s=0.1,
           joints=INDEX_JOINTS):
    index = NameIndex(joints)
    return parse_reference(index, names, positions, velocities, accelerations, efforts,
                           duration_s, joint_limits_rad(joints))


def test_reference_for_some_of_our_joints_is_scattered_into_our_order():
    update = _parse(['thumb_pip', 'index_pip', 'index_abd'], [0.1, 0.35, -0.1],
                    velocities=[0.0, 0.5, 0.0], efforts=[0.0, -0.02, 0.0])
    assert isinstance(update, ReferenceUpdate)
    assert update.mask.tolist() == [True, False, True]
    assert update.position_rad[2] == 0.35 and update.position_rad[0] == -0.1
    assert update.velocity_rad_s[2] == 0.5
    assert update.effort_nm[2] == -0.02
    assert update.acceleration_rad_s2.tolist() == [0.0, 0.0, 0.0]  # empty means 0
    assert update.duration_s == 0.1


def test_reference_for_other_joints_only_is_ignored():
    assert _parse(['ring_pip'], [0.2]) is None


@pytest.mark.parametrize(('kwargs', 'reason'), [
    ({'names': [], 'positions': []}, Rejection.EMPTY),
    ({'names': ['index_pip', 'index_mcp'], 'positions': [0.1]}, Rejection.LENGTH),
    ({'names': ['index_pip'], 'positions': [0.1], 'velocities': [0.0, 1.0]}, Rejection.LENGTH),
    ({'names': ['index_pip', 'index_pip'], 'positions': [0.1, 0.2]}, Rejection.DUPLICATE),
    ({'names': ['index_pip', 'pinky_pip'], 'positions': [0.1, 0.2]}, Rejection.UNKNOWN),
    ({'names': ['index_pip'], 'positions': [math.nan]}, Rejection.NON_FINITE),
    ({'names': ['index_pip'], 'positions': [0.1], 'velocities': [math.inf]},
     Rejection.NON_FINITE),
    ({'names': ['index_pip'], 'positions': [math.radians(111.0)]}, Rejection.OUT_OF_RANGE),
    ({'names': ['index_abd'], 'positions': [math.radians(-31.0)]}, Rejection.OUT_OF_RANGE),
    ({'names': ['index_pip'], 'positions': [0.1], 'efforts': [5.0]}, Rejection.OUT_OF_RANGE),
    ({'names': ['index_pip'], 'positions': [0.1], 'duration_s': -1.0}, Rejection.TIME),
    ({'names': ['index_pip'], 'positions': [0.1], 'duration_s': math.nan}, Rejection.TIME),
])
def test_bad_references_are_rejected_with_a_reason(kwargs, reason):
    result = _parse(**kwargs)
    assert isinstance(result, Rejected)
    assert result.reason is reason
    assert result.detail


def test_state_is_gathered_in_our_order_and_must_hold_all_our_joints():
    index = NameIndex(INDEX_JOINTS)
    names = ['index_pip', 'thumb_abd', 'index_abd', 'index_mcp', 'index_dip']
    sample = gather_state(index, names, [3.0, 9.0, 1.0, 2.0, 3.0], [30, 90, 10, 20, 30],
                          [0.3, 0.9, 0.1, 0.2, 0.0])
    assert not isinstance(sample, Rejected)
    np.testing.assert_array_equal(sample.position, [1.0, 2.0, 3.0])
    np.testing.assert_array_equal(sample.velocity, [10.0, 20.0, 30.0])
    np.testing.assert_array_equal(sample.effort, [0.1, 0.2, 0.3])
    missing = gather_state(index, ['index_pip'], [1.0], [0.0], [0.0])
    assert isinstance(missing, Rejected) and missing.reason is Rejection.MISSING
    short = gather_state(index, list(INDEX_JOINTS), [1.0, 2.0, 3.0], [0.0], [0.0, 0.0, 0.0])
    assert isinstance(short, Rejected) and short.reason is Rejection.LENGTH


def test_controller_state_round_trip():
    joints = ('index_pip', 'ring_pip')
    names = state_names(joints)
    assert names[:len(FIELDS)] == [f'index_pip/{field}' for field in FIELDS]
    values = pack_state([0, 1], [0.1, 0.2], [1.0, 2.0], [0.01, 0.02], [5.0, 6.0], [0.5, -0.5])
    decoded = decode_state(names, values.tolist())
    assert decoded['ring_pip'] == {'mode': 1.0, 'theta_d': 0.2, 'theta_dot_d': 2.0,
                                   'tau_d': 0.02, 's': 6.0, 'u': -0.5}
    assert decoded['index_pip']['u'] == 0.5
    with pytest.raises(ValueError, match='12 names but 3 values'):
        decode_state(names, [1.0, 2.0, 3.0])
