"""ROS-free parts of the controller node and of the experiment over ROS (no processes).

* :mod:`dlr_hand_control.joint_state_cdr` against rclpy's own serializer (round trips both
  ways, malformed bytes);
* :mod:`dlr_hand_control.reference_schedule`: order, windows, lateness, feasible durations;
* :mod:`dlr_hand_control.experiments.from_topics`: node parameters, stamped references, and
  an offline run encoded as the four topics rebuilds the offline metrics exactly.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from rclpy.serialization import deserialize_message, serialize_message
from sensor_msgs.msg import JointState

from dlr_hand_control.control.reference import (
    JointReference,
    QuinticTrajectory,
    evaluate,
    quintic_coefficients,
    rest_to_rest_duration_s,
)
from dlr_hand_control.controller_state import pack_state, state_names
from dlr_hand_control.experiments import build_scenario, run_experiment
from dlr_hand_control.experiments.from_topics import (
    COMMANDS,
    CONTROLLER_STATE,
    JOINT_STATES,
    MOTOR_STATES,
    TopicDataError,
    controller_parameters,
    hand_sim_parameters,
    recording_from_topics,
    reference_events,
    ros_arguments,
)
from dlr_hand_control.experiments.metrics import METRICS
from dlr_hand_control.experiments.runner import build_plant
from dlr_hand_control.joint_io import ReferenceUpdate, Rejection
from dlr_hand_control.joint_state_cdr import (
    CdrError,
    JointStateDecoder,
    JointStateWriter,
    encode_joint_state,
)
from dlr_hand_control.reference_schedule import (
    ReferenceSchedule,
    feasible_duration_s,
    remaining_duration_s,
)
from dlr_hand_sim.plant import DIP_NAMES, JOINT_NAMES

DEG = math.pi / 180.0
BOUNDS = {'max_velocity_rad_s': 1.0, 'max_acceleration_rad_s2': 20.0,
          'max_jerk_rad_s3': 800.0}


# ------------------------------------------------------------------------------------ CDR
def _random_state(rng: np.random.Generator) -> JointState:
    msg = JointState()
    msg.header.stamp.sec = int(rng.integers(0, 2**31 - 1))
    msg.header.stamp.nanosec = int(rng.integers(0, 10**9))
    msg.header.frame_id = 'f' * int(rng.integers(0, 7))
    msg.name = [''.join(chr(97 + int(c)) for c in rng.integers(0, 26, int(rng.integers(0, 9))))
                for _ in range(int(rng.integers(0, 17)))]
    msg.position = rng.normal(size=int(rng.integers(0, 5))).tolist()
    msg.velocity = rng.normal(size=int(rng.integers(0, 5))).tolist()
    msg.effort = rng.normal(size=int(rng.integers(0, 5))).tolist()
    return msg


def test_decoder_and_encoder_round_trip_with_rclpy():
    rng = np.random.default_rng(7)
    decoder = JointStateDecoder()
    for _ in range(300):
        msg = _random_state(rng)
        decoded = decoder.decode(serialize_message(msg))
        assert decoded.stamp_ns == msg.header.stamp.sec * 10**9 + msg.header.stamp.nanosec
        assert decoded.names == tuple(msg.name)
        assert decoded.position.tolist() == list(msg.position)
        assert decoded.velocity.tolist() == list(msg.velocity)
        assert decoded.effort.tolist() == list(msg.effort)
        ours = encode_joint_state(decoded.stamp_ns, list(msg.name), msg.position, msg.velocity,
                                  msg.effort, frame_id=msg.header.frame_id)
        assert deserialize_message(ours, JointState) == msg


def test_writer_rewrites_in_place_and_decoder_cache_follows_new_names():
    names = [*JOINT_NAMES, *DIP_NAMES]
    writer = JointStateWriter(names, position=16, velocity=16, effort=16)
    decoder = JointStateDecoder()
    for k in range(3):
        writer.position[:] = np.arange(16) + k
        writer.effort[:] = -k
        blob = writer.serialized(1_000_000 * k + 5)
        back = deserialize_message(blob, JointState)
        assert list(back.name) == names and back.header.stamp.nanosec == 1_000_000 * k + 5
        assert list(back.position) == (np.arange(16) + k).tolist()
        assert decoder.decode(blob).effort.tolist() == [-k] * 16
    # Same length, other names: the cached layout must not be reused.
    other = encode_joint_state(5, [name.upper() for name in names], np.zeros(16), np.zeros(16),
                               np.zeros(16))
    assert decoder.decode(other).names[0] == 'THUMB_ABD'


@pytest.mark.parametrize('blob', [b'', b'\x00\x01\x00\x00', b'\x01\x00\x00\x00' + bytes(40)])
def test_malformed_bytes_are_cdr_errors(blob: bytes):
    with pytest.raises(CdrError):
        JointStateDecoder().decode(blob)


def test_truncated_message_is_a_cdr_error():
    blob = encode_joint_state(1, list(JOINT_NAMES), np.ones(12), np.ones(12), np.ones(12))
    with pytest.raises(CdrError, match='truncated'):
        JointStateDecoder().decode(blob[:-9])


# ---------------------------------------------------------------------- reference schedule
def _update(count: int, joint: int, position_rad: float, duration_s: float,
            velocity_rad_s: float = 0.0) -> ReferenceUpdate:
    mask = np.arange(count) == joint
    zeros = np.zeros(count)
    return ReferenceUpdate(mask, np.where(mask, position_rad, 0.0),
                           np.where(mask, velocity_rad_s, 0.0), zeros, zeros, duration_s)


def test_schedule_hands_out_targets_by_stamp_then_arrival_within_half_a_period():
    schedule = ReferenceSchedule()
    updates = [_update(3, 0, 0.1 * i, 0.5) for i in range(4)]
    assert schedule.add(2_000_000, updates[0], None) is None
    assert schedule.add(1_000_000, updates[1], None) is None
    assert schedule.add(2_000_000, updates[2], None) is None
    assert schedule.add(0, updates[3], None) is None  # unstamped: at the next cycle
    assert len(schedule) == 4
    assert [t.update for t in schedule.due(0, 500_000)] == [updates[3]]
    assert schedule.due(500_000 - 1, 500_000) == []
    assert [t.update for t in schedule.due(1_000_000, 500_000)] == [updates[1]]
    assert [t.update for t in schedule.due(1_600_000, 500_000)] == [updates[0], updates[2]]
    assert len(schedule) == 0


def test_schedule_rejects_far_future_negative_and_overflow():
    schedule = ReferenceSchedule(capacity=2, max_lead_ns=10**9)
    update = _update(1, 0, 0.1, 0.1)
    far = schedule.add(3 * 10**9, update, latest_state_ns=10**9)
    assert far is not None and far.reason is Rejection.TIME and 'ahead' in far.detail
    assert schedule.add(-5, update, None) is not None
    assert schedule.add(5, update, None) is None and schedule.add(6, update, None) is None
    full = schedule.add(7, update, None)
    assert full is not None and 'waiting' in full.detail
    assert schedule.clear() == 2 and len(schedule) == 0


def test_late_target_still_ends_at_stamp_plus_time_from_start():
    schedule = ReferenceSchedule()
    schedule.add(1_000_000_000, _update(1, 0, 0.2, 0.5), None)
    target = schedule.due(1_100_000_000, 500_000)[0]
    duration, late = remaining_duration_s(target, 1_100_000_000, 500_000)
    assert late and duration == pytest.approx(0.4)
    on_time = remaining_duration_s(target, 1_000_400_000, 500_000)
    assert on_time == (0.5, False)


def test_feasible_duration_keeps_feasible_segments_and_stretches_steps():
    count = 3
    present = JointReference.hold(np.zeros(count))
    smooth = _update(count, 2, 20 * DEG, 0.8)  # fig7b: peak 0.82 rad/s
    assert feasible_duration_s(present, smooth, 0.8, **BOUNDS)[2] == 0.8
    step = _update(count, 2, 20 * DEG, 0.0)
    stretched = feasible_duration_s(present, step, 0.0, **BOUNDS)
    assert stretched[2] >= rest_to_rest_duration_s(20 * DEG, **BOUNDS) * 0.999
    assert stretched[0] == stretched[1] == pytest.approx(1e-3)  # not addressed
    # The stretched quintic respects the bounds.
    c = quintic_coefficients((np.zeros(1), np.zeros(1), np.zeros(1)),
                             (np.array([20 * DEG]), np.zeros(1), np.zeros(1)),
                             np.array([stretched[2]]))
    tau = np.linspace(0.0, stretched[2], 201)[:, None]
    speed = c[1] + tau * (2 * c[2] + tau * (3 * c[3] + tau * (4 * c[4] + tau * 5 * c[5])))
    assert np.max(np.abs(speed)) <= 1.0 + 1e-6


def test_feasible_duration_uses_the_actual_start_speed():
    """A cruise at 50°/s (fig7d's ramp) is feasible; a rest-to-rest check would stretch it."""
    speed = 50 * DEG
    trajectory = QuinticTrajectory.hold(np.zeros(1))
    present = evaluate(trajectory, 0.0)._replace(velocity_rad_s=np.array([speed]))
    cruise = _update(1, 0, speed * 0.32, 0.32, velocity_rad_s=speed)
    assert feasible_duration_s(present, cruise, 0.32, **BOUNDS)[0] == pytest.approx(0.32)
    assert rest_to_rest_duration_s(speed * 0.32, **BOUNDS) > 0.45


# ---------------------------------------------------------------- experiment over ROS, ROS-free
def test_node_parameters_of_the_scenarios():
    fig7c = build_scenario('fig7c')
    sim = hand_sim_parameters(fig7c, rate_hz=1000.0, lockstep=True)
    assert sim['sim_mode'] == 'lockstep'
    assert sim['initial_positions'][JOINT_NAMES.index('index_pip')] == pytest.approx(12 * DEG)
    assert sim['plant.joints.index_pip.environment.lower_obstacle_rad'] == pytest.approx(
        10 * DEG)
    assert 'plant.joints.index_pip.environment.upper_obstacle_rad' not in sim
    assert sim['engine'] == 'auto'
    controller = controller_parameters(build_scenario('fig7d', observer=False), rate_hz=500.0,
                                       engine='reference')
    assert controller == {'engine': 'reference', 'nominal_period': 0.002,
                          'enforce_reference_bounds': False, 'observer.enabled': False}
    arguments = ros_arguments({'a': True, 'b': 0.1, 'c': [0.0, 1.5], 'd': 'lockstep'})
    assert arguments == ['-p', 'a:=true', '-p', 'b:=0.1', '-p', 'c:=[0.0,1.5]', '-p',
                         'd:=lockstep']


def test_reference_events_are_the_scenario_segments_stamped():
    scenario = build_scenario('fig7d')
    events = reference_events(scenario, start_ns=1_000_000)
    assert len(events) == len(scenario.segments)
    for event, segment in zip(events, scenario.segments, strict=True):
        assert event.start_ns == 1_000_000 + round(segment.time_s * 1e9)
        assert (event.position_rad, event.velocity_rad_s, event.duration_s) == (
            segment.position_rad, segment.velocity_rad_s, segment.duration_s)


def _as_topics(recording, start_ns: int) -> dict[str, list[bytes]]:
    """Encode an offline recording as the messages the ROS run would have received."""
    names = list(recording.joint_names)
    dips = list(DIP_NAMES)
    s = recording.signals
    topics: dict[str, list[bytes]] = {JOINT_STATES: [], MOTOR_STATES: [], COMMANDS: [],
                                      CONTROLLER_STATE: []}
    labels = state_names(names)
    for k in range(len(recording.time_s)):
        stamp = start_ns + int(recording.stamp_ns[k])
        topics[JOINT_STATES].append(encode_joint_state(
            stamp, names + dips,
            np.concatenate((s['measured.joint_angle_rad'][k], s['measured.dip_angle_rad'][k])),
            np.concatenate((s['measured.joint_velocity_rad_s'][k], np.zeros(4))),
            np.concatenate((s['measured.joint_torque_nm'][k], np.zeros(4)))))
        topics[MOTOR_STATES].append(encode_joint_state(
            stamp, names, s['measured.motor_angle_rad'][k], s['measured.motor_velocity_rad_s'][k],
            s['measured.motor_current_a'][k]))
        command = s['status.current_command_a'][k]
        topics[COMMANDS].append(encode_joint_state(stamp, names, effort=command))
        topics[CONTROLLER_STATE].append(encode_joint_state(stamp, labels, pack_state(
            s['status.mode'][k], s['status.target_rad'][k], s['status.target_velocity_rad_s'][k],
            s['status.desired_torque_nm'][k], s['status.surface'][k], command)))
    return topics


def test_an_offline_run_as_topics_gives_the_offline_metrics():
    offline, recording = run_experiment('fig7d')
    topics = _as_topics(recording, start_ns=1_000_000)
    plant = build_plant(recording.scenario)
    rebuilt, report = recording_from_topics(recording.scenario, recording.config, plant, topics,
                                            start_ns=1_000_000, dt_s=1e-3, lockstep=True)
    assert report.missing == dict.fromkeys(topics, 0)
    again = METRICS['fig7d'](rebuilt)
    assert again.metrics == offline.metrics
    np.testing.assert_array_equal(rebuilt.signals['measured.environment_torque_nm'],
                                  recording.signals['measured.environment_torque_nm'])
    # A lost cycle is an error naming the topic.
    del topics[COMMANDS][100]
    with pytest.raises(TopicDataError, match=r'motor_current_command.*cycle 100'):
        recording_from_topics(recording.scenario, recording.config, plant, topics,
                              start_ns=1_000_000, dt_s=1e-3, lockstep=True)
