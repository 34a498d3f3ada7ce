"""Moving header stamps in serialised messages (dlr_hand_control/bag/restamp.py), ROS-free."""

from __future__ import annotations

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from dlr_hand_control.bag import BagError, read_stamp_ns, with_stamp_ns

TYPESTORE = get_typestore(Stores.ROS2_JAZZY)
JointState = TYPESTORE.types['sensor_msgs/msg/JointState']
Header = TYPESTORE.types['std_msgs/msg/Header']
Time = TYPESTORE.types['builtin_interfaces/msg/Time']


def _joint_state(sec: int, nanosec: int) -> object:
    return JointState(header=Header(stamp=Time(sec=sec, nanosec=nanosec), frame_id='palm'),
                      name=['index_mcp', 'index_pip'], position=np.array([0.1, -0.2]),
                      velocity=np.array([1.5, 2.5]), effort=np.array([], dtype=float))


@pytest.mark.parametrize('little_endian', [True, False])
def test_restamping_changes_the_stamp_and_nothing_else(little_endian):
    msg = _joint_state(12, 345_000_000)
    data = bytes(TYPESTORE.serialize_cdr(msg, JointState.__msgtype__,
                                         little_endian=little_endian))
    assert read_stamp_ns(data) == 12_345_000_000
    moved = with_stamp_ns(data, 3_000_000_007)
    assert len(moved) == len(data) and read_stamp_ns(moved) == 3_000_000_007
    back = TYPESTORE.deserialize_cdr(moved, JointState.__msgtype__)
    assert (back.header.stamp.sec, back.header.stamp.nanosec) == (3, 7)
    assert back.header.frame_id == 'palm' and list(back.name) == ['index_mcp', 'index_pip']
    assert list(back.position) == [0.1, -0.2] and list(back.velocity) == [1.5, 2.5]


@pytest.mark.parametrize('data', [b'', b'\x00\x01\x00\x00', b'\x00\x07' + bytes(12),
                                  b'\x01\x01' + bytes(12)])
def test_bytes_that_are_not_plain_cdr_with_a_header_are_refused(data):
    with pytest.raises(BagError, match='not a CDR message with a header'):
        read_stamp_ns(data)
    with pytest.raises(BagError, match='not a CDR message with a header'):
        with_stamp_ns(data, 0)


def test_a_negative_stamp_is_refused():
    data = bytes(TYPESTORE.serialize_cdr(_joint_state(1, 0), JointState.__msgtype__))
    with pytest.raises(BagError, match='negative time'):
        with_stamp_ns(data, -1)
