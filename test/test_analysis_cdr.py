"""Vectorised CDR decoding/encoding against rosbags, and the controller-state encoding."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from rosbags.typesys import Stores, get_typestore

from dlr_hand_control.analysis.cdr import (
    JointStateDecoder,
    TrajectoryDecoder,
    encode_joint_states,
    encode_trajectories,
)
from dlr_hand_control.bag import BagReader, BagWriter, McapScanner, WriterOptions
from dlr_hand_control.controller_state import (
    EncodedMode,
    decode_rows,
    decode_state,
    layout,
    pack_state,
    state_names,
)

STORE = get_typestore(Stores.ROS2_JAZZY)
JS = STORE.types['sensor_msgs/msg/JointState']
JT = STORE.types['trajectory_msgs/msg/JointTrajectory']
JP = STORE.types['trajectory_msgs/msg/JointTrajectoryPoint']
HEADER = STORE.types['std_msgs/msg/Header']
TIME = STORE.types['builtin_interfaces/msg/Time']
DURATION = STORE.types['builtin_interfaces/msg/Duration']
T0 = 1_700_000_000_000_000_000


def joint_state(rng: np.random.Generator, index: int) -> object:
    """A JointState with one of several layouts (names, frame ids, empty arrays)."""
    kind = index % 5
    names = [['a', 'b', 'c'], ['thumb_abd', 'index_pip'], ['x'], ['a', 'b', 'c'], []][kind]
    n = len(names)
    velocity = np.zeros(0) if kind == 3 else rng.normal(size=n)
    return JS(header=HEADER(stamp=TIME(sec=1000 + index, nanosec=index * 7),
                            frame_id='' if kind != 1 else 'hand'),
              name=names, position=rng.normal(size=n), velocity=velocity,
              effort=rng.normal(size=n))


def trajectory(rng: np.random.Generator, index: int) -> object:
    names = ['index_pip', 'index_mcp'] if index % 2 else ['ring_pip']
    n = len(names)
    points = [JP(positions=rng.normal(size=n), velocities=rng.normal(size=n),
                 accelerations=np.zeros(0) if index % 3 else rng.normal(size=n),
                 effort=rng.normal(size=n) if index % 4 == 0 else np.zeros(0),
                 time_from_start=DURATION(sec=index % 3, nanosec=index))
              for _ in range(1 + index % 2)]
    return JT(header=HEADER(stamp=TIME(sec=0, nanosec=0), frame_id=''), joint_names=names,
              points=points)


def write(path: Path, messages: dict[str, list[bytes]]) -> None:
    with BagWriter(path, options=WriterOptions(chunk_max_bytes=4000, fsync=False)) as writer:
        handles = {t: writer.add_topic(t, 'trajectory_msgs/msg/JointTrajectory' if t == '/ref'
                                       else 'sensor_msgs/msg/JointState') for t in messages}
        for topic, payloads in messages.items():
            for index, payload in enumerate(payloads):
                writer.write(handles[topic], T0 + index, payload)


def test_joint_state_decoding_equals_rosbags(tmp_path: Path) -> None:
    rng = np.random.default_rng(3)
    messages = [joint_state(rng, i) for i in range(400)]
    payloads = [bytes(STORE.serialize_cdr(m, JS.__msgtype__)) for m in messages]
    payloads.insert(17, b'\x00\x01\x00\x00garbage')  # not a JointState: counted, not raised
    write(tmp_path / 'bag', {'/js': payloads})
    decoder = JointStateDecoder()
    for block in McapScanner(tmp_path / 'bag').blocks():
        decoder.add_block(block)
    assert decoder.count == 400
    assert decoder.rejected == 1
    groups = {g.names: g for g in decoder.groups()}
    assert set(groups) == {('a', 'b', 'c'), ('thumb_abd', 'index_pip'), ('x',), ()}
    expected: dict[tuple[str, ...], list[object]] = {}
    for message in messages:
        expected.setdefault(tuple(message.name), []).append(message)
    for names, group in groups.items():
        wanted = expected[names]
        assert group.stamp_ns.tolist() == [m.header.stamp.sec * 10**9 + m.header.stamp.nanosec
                                           for m in wanted]
        for row, message in enumerate(wanted):
            assert np.array_equal(group.position[row], message.position)
            assert np.array_equal(group.effort[row], message.effort)
            if message.velocity.size:
                assert np.array_equal(group.velocity[row], message.velocity)
            else:
                assert np.isnan(group.velocity[row]).all()


def test_trajectory_decoding_takes_the_last_point(tmp_path: Path) -> None:
    rng = np.random.default_rng(5)
    messages = [trajectory(rng, i) for i in range(60)]
    write(tmp_path / 'bag', {'/ref': [bytes(STORE.serialize_cdr(m, JT.__msgtype__))
                                      for m in messages]})
    decoder = TrajectoryDecoder()
    for block in McapScanner(tmp_path / 'bag').blocks():
        decoder.add_block(block)
    assert decoder.count == 60
    assert decoder.rejected == 0
    groups = {g.names: g for g in decoder.groups()}
    for names, group in groups.items():
        wanted = [m for m in messages if tuple(m.joint_names) == names]
        for row, message in enumerate(wanted):
            point = message.points[-1]
            assert np.array_equal(group.positions[row], point.positions)
            assert np.array_equal(group.velocities[row], point.velocities)
            if point.effort.size:
                assert np.array_equal(group.effort[row], point.effort)
            else:
                assert np.isnan(group.effort[row]).all()
            tfs = point.time_from_start
            assert group.time_from_start_ns[row] == tfs.sec * 10**9 + tfs.nanosec


def test_encoders_match_rosbags_serialization() -> None:
    rng = np.random.default_rng(7)
    names = ['thumb_abd', 'index_pip', 'ring_dip']
    stamps = np.array([0, 999_999_999, 1_700_000_000_123_456_789])
    pos, vel = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    for velocity in (vel, None):
        encoded = encode_joint_states(names, stamps, pos, velocity, None, frame_id='f')
        for row in range(3):
            sec, nanosec = divmod(int(stamps[row]), 10**9)
            message = JS(header=HEADER(stamp=TIME(sec=sec, nanosec=nanosec), frame_id='f'),
                         name=names, position=pos[row],
                         velocity=np.zeros(0) if velocity is None else velocity[row],
                         effort=np.zeros(0))
            assert encoded[row] == bytes(STORE.serialize_cdr(message, JS.__msgtype__))
    encoded = encode_trajectories(names, stamps, pos, vel, None, pos,
                                  np.array([1, 2, 3_000_000_001]))
    message = JT(header=HEADER(stamp=TIME(sec=1700000000, nanosec=123456789), frame_id=''),
                 joint_names=names,
                 points=[JP(positions=pos[2], velocities=vel[2], accelerations=np.zeros(0),
                            effort=pos[2], time_from_start=DURATION(sec=3, nanosec=1))])
    assert encoded[2] == bytes(STORE.serialize_cdr(message, JT.__msgtype__))


def test_rosbags_reads_what_the_encoder_wrote(tmp_path: Path) -> None:
    payloads = encode_joint_states(['a', 'b'], np.array([5, 6]), np.ones((2, 2)))
    write(tmp_path / 'bag', {'/js': payloads})
    with BagReader(tmp_path / 'bag') as reader:
        message = reader.deserialize(next(reader.records()))
    assert list(message.name) == ['a', 'b']
    assert message.header.stamp.nanosec == 5
    assert list(message.position) == [1.0, 1.0]
    assert message.velocity.size == 0


def test_controller_state_round_trip_and_rows() -> None:
    joints = ['index_pip', 'ring_abd']
    names = state_names(joints)
    assert names[:6] == ['index_pip/mode', 'index_pip/theta_d', 'index_pip/theta_dot_d',
                         'index_pip/tau_d', 'index_pip/s', 'index_pip/u']
    one = pack_state([0.0, 1.0], [0.1, 0.2], [1.0, 2.0], [0.01, 0.02], [5.0, 6.0], [0.5, 0.6])
    two = pack_state([1.0, 1.0], [0.3, 0.4], [3.0, 4.0], [0.03, 0.04], [7.0, 8.0], [0.7, 0.8])
    assert decode_state(names, one)['ring_abd'] == {
        'mode': 1.0, 'theta_d': 0.2, 'theta_dot_d': 2.0, 'tau_d': 0.02, 's': 6.0, 'u': 0.6}
    rows = decode_rows(names, np.vstack([one, two]))
    assert rows.joints == ('index_pip', 'ring_abd')
    assert rows.mode.tolist() == [[EncodedMode.FREE, EncodedMode.CONTACT], [1, 1]]
    assert rows.theta_d_rad.tolist() == [[0.1, 0.2], [0.3, 0.4]]
    assert rows.u_a[1].tolist() == [0.7, 0.8]
    # Any order of the names decodes (a reader must not rely on joint-major order).
    shuffled = list(reversed(names))
    rows = decode_rows(shuffled, np.vstack([one[::-1]]))
    assert rows.joints == ('ring_abd', 'index_pip')
    assert rows.tau_d_nm.tolist() == [[0.02, 0.01]]


@pytest.mark.parametrize(('names', 'match'), [
    (('index_pip/mode', 'index_pip/speed'), 'not <joint>/<field>'),
    (('nojoint',), 'not <joint>/<field>'),
    ((*state_names(['a']), 'a/mode'), 'twice'),
    (tuple(state_names(['a']))[:5], 'lacks u'),
])
def test_controller_state_layout_errors(names: tuple[str, ...], match: str) -> None:
    with pytest.raises(ValueError, match=match):
        layout(names)
