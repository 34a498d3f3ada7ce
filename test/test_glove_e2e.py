"""Glove → bridge → controller → hand, end to end over ROS (issue 5).

hand_sim (lockstep, no obstacles), one joint_controller for all 12 joints, glove_bridge and
glove_publisher run as processes, the glove nodes on sim time (the controller's time is the
state stamps, as `dlr-hand bringup` runs it in lockstep). The test records the references the
bridge publishes and the joint angles the hand reports, and compares them on the hand's stamps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from ros_helpers import decoded_states
from sensor_msgs.msg import JointState
from trajectory_msgs.msg import JointTrajectory

from dlr_hand_sim.plant.joints import JOINT_NAMES

pytestmark = pytest.mark.ros

POWER_GRASP_S = 5.0  # open 0.5 s, close 1.2 s + 0.3 s, hold 1.5 s, release 1.2 s + 0.3 s


def _stamp_s(msg) -> float:
    return msg.header.stamp.sec + msg.header.stamp.nanosec * 1e-9


def _start_suite(harness, *glove_args: str) -> None:
    sim_time = ['-p', 'use_sim_time:=true']
    # Simulation time stands still until the controller answered hand_sim's first state and
    # hand_sim's /clock writer matched both glove nodes (lockstep_clock_subscribers:=2): the
    # glove nodes then connect to /clock on an idle machine (started beside a lockstep loop
    # that already took both cores, the bridge was seen never to get /clock, 10-30° RMS).
    harness.start_node('hand_sim', 'hand_sim', '--ros-args', '--params-file',
                       'config/hand_sim.yaml', '-p', 'sim_mode:=lockstep',
                       '-p', 'lockstep_clock_subscribers:=2')
    # Without use_sim_time, as `dlr-hand bringup` starts it in lockstep (its time is the state
    # stamps): it is no /clock reader, so the two that hand_sim waits for are the glove nodes.
    harness.start_node('joint_controller', 'joint_controller', '--ros-args', '--params-file',
                       'config/joint_controller.yaml')
    # The bridge limited to what the hand can do (at 5 A the motor's viscous damping allows
    # 1.19 rad/s at the joint): the built-in grasp peaks at ~2.3 rad/s, which the bridge's
    # default limit (3 rad/s, made for faster hands) would pass on to the controllers.
    harness.start_node('glove_bridge', 'glove_bridge', '--ros-args', '--params-file',
                       'config/glove_bridge.yaml', *sim_time,
                       '-p', 'max_joint_speed_rad_s:=1.0', '-p', 'max_joint_accel_rad_s2:=20.0')
    # The glove publisher last, once the controller listens to the bridge: references are
    # volatile, and with the controller started last its reader matched the bridge's writer up
    # to 1.1 s of simulation time after the glove began (seen 2 runs in 5): the grasp's start
    # never reached it and the joint trailed the glove by 0.8 s (20-50° RMS).
    harness.wait_for('the controller and this node on /hand/reference', lambda: (
        harness.node.count_subscribers('/hand/reference') >= 2
        and harness.node.count_publishers('/hand/reference') >= 1
        and harness.node.count_subscribers('/clock') >= 1), 60.0)
    harness.spin(0.5)  # the bridge's side of the match (discovery)
    harness.start_node('glove_publisher', 'glove_publisher', '--ros-args', '--params-file',
                       'config/glove_publisher.yaml', *sim_time, *glove_args)


def _tracking(references, states, *, after_s: float) -> dict[str, tuple[np.ndarray, np.ndarray]]:
    """Per joint: RMS and max |joint − reference| [deg] over states later than ``after_s``.

    ``path``: against the path the references describe (point k is to be reached at its
    stamp + time_from_start, linear in between: what the controller's quintics track).
    ``held``: against the point last published at or before each state (zero-order hold),
    which also counts the designed lead of one glove period (≈0.6° at 1 rad/s).
    """
    ref_t = np.array([_stamp_s(m) for m in references])
    due_t = ref_t + np.array([m.points[0].time_from_start.sec
                              + m.points[0].time_from_start.nanosec * 1e-9 for m in references])
    order = list(references[0].joint_names)
    ref_pos = np.array([[m.points[0].positions[order.index(j)] for j in JOINT_NAMES]
                        for m in references])
    states = decoded_states(states)
    state_t = np.array([m.stamp_ns * 1e-9 for m in states])
    index = [list(states[0].names).index(j) for j in JOINT_NAMES]
    joint_pos = np.array([[m.position[i] for i in index] for m in states])
    keep = (state_t >= ref_t[0] + after_s) & (state_t <= ref_t[-1])
    held = ref_pos[np.searchsorted(ref_t, state_t[keep], side='right') - 1]
    path = np.column_stack([np.interp(state_t[keep], due_t, ref_pos[:, j])
                            for j in range(len(JOINT_NAMES))])
    out = {}
    for name, wanted in (('path', path), ('held', held)):
        error_deg = np.degrees(np.abs(joint_pos[keep] - wanted))
        out[name] = np.sqrt(np.mean(error_deg ** 2, axis=0)), error_deg.max(axis=0)
    return out


def test_hand_follows_a_power_grasp_from_the_glove(ros_harness):
    harness = ros_harness
    references = harness.collect('/hand/reference', JointTrajectory)
    states = harness.collect('/hand/joint_states', JointState, raw=True)
    _start_suite(harness, '-p', 'motion:=power_grasp', '-p', 'loop:=false')
    harness.wait_for('the glove grasp to play', lambda: bool(references.messages) and (
        _stamp_s(references.messages[-1]) - _stamp_s(references.messages[0])
        > POWER_GRASP_S - 0.2), seconds=240)
    assert len(states.messages) > 1000
    tracking = _tracking(references.messages, states.messages, after_s=0.5)
    rms_deg, max_deg = tracking['path']
    span = np.degrees(np.ptp([m.points[0].positions for m in references.messages], axis=0))
    assert span.max() > 60.0  # a real fist, not a hand at rest
    # Judged against the reference path (see _tracking). What remains is the controller's lag
    # and the references' delivery in simulation time (lockstep does not wait for the glove):
    # 0.63-0.78° RMS and 1.75-2.33° max in 5 runs (2026-12-22; against the held points
    # 0.86-1.01° and 2.0-2.77°, which is what this test measured before, against these bounds).
    held_rms, held_max = tracking['held']
    print(f'tracking: worst RMS {rms_deg.max():.3f}°, worst max {max_deg.max():.3f}° against '
          f'the reference path; {held_rms.max():.3f}° and {held_max.max():.3f}° against the '
          'last published point')
    assert rms_deg.max() <= 1.0, dict(zip(JOINT_NAMES, rms_deg.round(3), strict=True))
    assert max_deg.max() <= 3.0, dict(zip(JOINT_NAMES, max_deg.round(3), strict=True))


def test_glove_loss_holds_and_bad_frames_do_not_move_the_hand(ros_harness):
    harness = ros_harness
    states = harness.collect('/hand/joint_states', JointState)
    references = harness.collect('/hand/reference', JointTrajectory)
    _start_suite(harness, '-p', 'motion:=open', '-p', 'loop:=false')
    harness.wait_for('the hand to be driven', lambda: len(references.messages) > 50,
                     seconds=240)
    glove = harness.node.create_publisher(JointState, '/glove/joint_states', 10)
    # The built-in glove stops after its motion: the bridge holds the last reference.
    harness.stop('glove_publisher')
    harness.spin(3.0)  # the bridge brakes to its last target and then holds it
    held = len(references.messages)
    hold_angles = np.array(states.messages[-1].position[:len(JOINT_NAMES)])
    # Garbage frames of every kind: none may reach the hand.
    from dlr_hand_control.glove.profile import load_profile

    names = list(load_profile('config/glove_profiles/cyberglove_22.yaml').sensor_names)
    bad = [JointState(name=names, position=[math.nan] * len(names)),
           JointState(name=names[:-1], position=[1.0] * (len(names) - 1)),
           JointState(name=[*names[:-1], 'sixth_finger'], position=[1.0] * len(names)),
           JointState(name=names, position=[50.0] * len(names))]
    for _ in range(20):
        for msg in bad:
            msg.header.stamp = harness.node.get_clock().now().to_msg()
            glove.publish(msg)
        harness.spin(0.05)
    harness.spin(2.0)
    later = np.array(states.messages[-1].position[:len(JOINT_NAMES)])
    # The controllers are still settling on the held reference (the dynamic reference closes
    # the last hundredths of a degree over seconds: up to 0.051° seen in 2 s); a bad frame that
    # got through would move a joint by degrees (every garbage frame asks for 50 rad or a fist).
    # That no bad frame reached the controllers is asserted exactly below.
    assert np.degrees(np.abs(later - hold_angles)).max() < 0.2
    # While the glove is garbage, the bridge re-publishes only the held reference.
    for msg in references.messages[held:]:
        np.testing.assert_allclose(msg.points[0].positions,
                                   references.messages[held - 1].points[0].positions,
                                   atol=1e-9)
