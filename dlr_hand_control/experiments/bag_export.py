"""Write an offline experiment as a rosbag2 bag (MCAP), with the ROS suite's topics.

Topics and encodings are those of docs/interfaces.md (stamps are simulation time):

* ``/hand/joint_states`` (sensor_msgs/JointState): the 12 actuated joints then the coupled DIP
  joints; position = PSD angle [rad], velocity [rad/s], effort = joint torque [N·m] (DIP
  joints: position only, velocity and effort 0);
* ``/hand/motor_states`` (JointState): position = Hall motor angle as joint angle [rad],
  velocity [rad/s], effort = motor current [A];
* ``/hand/motor_current_command`` (JointState): effort = commanded current [A];
* ``/hand/controller/state`` (JointState): ``<joint>/<field>`` names, values in position, see
  :mod:`dlr_hand_control.controller_state`;
* ``/hand/reference`` (trajectory_msgs/JointTrajectory): one message per reference segment of
  the scenario (and one holding every joint at the start), as a sender on ROS would publish.

Messages are serialised with the rosbags Jazzy typestore (no rclpy) and written by
:class:`~dlr_hand_control.bag.BagWriter`. QoS metadata mirrors ``STATE_QOS`` and
``REFERENCE_QOS`` of :mod:`dlr_hand_control.ros_common` (RELIABLE, VOLATILE, KEEP_LAST 10).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

import numpy as np
from rosbags.interfaces import Qos, QosDurability, QosHistory, QosLiveliness, QosReliability
from rosbags.interfaces import QosTime as _QosTime
from rosbags.typesys import Stores, get_typestore

from dlr_hand_control.bag import BagWriter
from dlr_hand_control.controller_state import pack_state, state_names
from dlr_hand_sim.plant import DIP_NAMES

if TYPE_CHECKING:
    from pathlib import Path

    from dlr_hand_control.experiments.runner import Recording

_STORE = get_typestore(Stores.ROS2_JAZZY)
_JOINT_STATE = 'sensor_msgs/msg/JointState'
_TRAJECTORY = 'trajectory_msgs/msg/JointTrajectory'


def _qos(depth: int = 10) -> Qos:
    zero = _QosTime(0, 0)
    return Qos(history=QosHistory.KEEP_LAST, depth=depth, reliability=QosReliability.RELIABLE,
               durability=QosDurability.VOLATILE, deadline=zero, lifespan=zero,
               liveliness=QosLiveliness.AUTOMATIC, liveliness_lease_duration=zero,
               avoid_ros_namespace_conventions=False)


def _header(stamp_ns: int) -> Any:
    types = _STORE.types
    sec, nanosec = divmod(int(stamp_ns), 1_000_000_000)
    return types['std_msgs/msg/Header'](
        stamp=types['builtin_interfaces/msg/Time'](sec=sec, nanosec=nanosec), frame_id='')


def _joint_state(stamp_ns: int, names: list[str], position: Any, velocity: Any,
                 effort: Any) -> memoryview:
    message = _STORE.types[_JOINT_STATE](
        header=_header(stamp_ns), name=names,
        position=np.asarray(position, dtype=np.float64),
        velocity=np.asarray(velocity, dtype=np.float64),
        effort=np.asarray(effort, dtype=np.float64))
    data: memoryview = _STORE.serialize_cdr(message, _JOINT_STATE)
    return data


def _trajectory(stamp_ns: int, names: list[str], position: Any, velocity: Any,
                duration_s: float) -> memoryview:
    types = _STORE.types
    sec, nanosec = divmod(round(duration_s * 1e9), 1_000_000_000)
    point = types['trajectory_msgs/msg/JointTrajectoryPoint'](
        positions=np.asarray(position, dtype=np.float64),
        velocities=np.asarray(velocity, dtype=np.float64),
        accelerations=np.zeros(len(names)), effort=np.zeros(0),
        time_from_start=types['builtin_interfaces/msg/Duration'](sec=sec, nanosec=nanosec))
    message = types[_TRAJECTORY](header=_header(stamp_ns), joint_names=names, points=[point])
    data: memoryview = _STORE.serialize_cdr(message, _TRAJECTORY)
    return data


def write_bag(recording: Recording, path: str | Path) -> dict[str, int]:
    """Write ``recording`` to a new bag directory ``path``; return the messages per topic.

    Raises:
        BagExistsError: ``path`` exists already (bags are never overwritten).
        BagWriteError: the bag cannot be written.
    """
    names = list(recording.joint_names)
    dips = [name for name in DIP_NAMES if name.replace('_dip', '_pip') in names]
    signals = recording.signals
    zeros_dip = np.zeros(len(dips))
    state_labels = state_names(names)
    custom = {'dlr_hand_control.experiment': recording.scenario.name,
              'dlr_hand_control.description': recording.scenario.description}
    with BagWriter(path, custom_data=custom) as bag:
        joints = bag.add_topic('/hand/joint_states', _JOINT_STATE, qos=[_qos()])
        motors = bag.add_topic('/hand/motor_states', _JOINT_STATE, qos=[_qos()])
        commands = bag.add_topic('/hand/motor_current_command', _JOINT_STATE, qos=[_qos()])
        states = bag.add_topic('/hand/controller/state', _JOINT_STATE, qos=[_qos()])
        references = bag.add_topic('/hand/reference', _TRAJECTORY, qos=[_qos()])
        segments = _reference_messages(recording)
        for k, stamp in enumerate(recording.stamp_ns.tolist()):
            while segments and segments[0][0] <= stamp:
                bag.write(references, stamp, segments.pop(0)[1])
            measured = {key: signals[f'measured.{key}'][k] for key in (
                'joint_angle_rad', 'joint_velocity_rad_s', 'joint_torque_nm', 'motor_angle_rad',
                'motor_velocity_rad_s', 'motor_current_a')}
            dip_angles = signals['measured.dip_angle_rad'][k]
            bag.write(joints, stamp, _joint_state(
                stamp, names + dips, np.concatenate((measured['joint_angle_rad'], dip_angles)),
                np.concatenate((measured['joint_velocity_rad_s'], zeros_dip)),
                np.concatenate((measured['joint_torque_nm'], zeros_dip))))
            bag.write(motors, stamp, _joint_state(
                stamp, names, measured['motor_angle_rad'], measured['motor_velocity_rad_s'],
                measured['motor_current_a']))
            command = signals['status.current_command_a'][k]
            bag.write(commands, stamp, _joint_state(stamp, names, np.zeros(0), np.zeros(0),
                                                    command))
            packed = pack_state(signals['status.mode'][k].astype(np.float64),
                                signals['status.target_rad'][k],
                                signals['status.target_velocity_rad_s'][k],
                                signals['status.desired_torque_nm'][k],
                                signals['status.surface'][k], command)
            bag.write(states, stamp, _joint_state(stamp, state_labels, packed, np.zeros(0),
                                                  np.zeros(0)))
        counts = bag.counts
    return counts


def _reference_messages(recording: Recording) -> list[tuple[int, memoryview]]:
    """(stamp, message) of the start hold and every segment of the scenario's joint."""
    names = list(recording.joint_names)
    start = recording.signals['reference.position_rad'][0]
    messages = [(0, _trajectory(0, names, start, np.zeros(len(names)), 0.001))]
    joint = [names[recording.joint_index]]
    for segment in recording.scenario.segments:
        stamp = round(segment.time_s * 1e9)
        messages.append((stamp, _trajectory(stamp, joint, [segment.position_rad],
                                            [segment.velocity_rad_s], segment.duration_s)))
    return messages
