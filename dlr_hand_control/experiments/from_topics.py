"""A Fig. 7 experiment over ROS, the ROS-free part: node parameters, references, recordings.

``dlr-hand experiment <name>`` without ``--offline`` (:mod:`dlr_hand_control.experiment_ros`)
runs the scenario of :mod:`.scenarios` through real ``hand_sim`` and ``joint_controller``
processes. This module holds everything of that run that needs no rclpy, so it is unit-tested
on its own:

* :func:`hand_sim_parameters` / :func:`controller_parameters` -- the scenario's environment
  and controller settings as node parameters (``-p name:=value``, :func:`ros_arguments`);
* :func:`reference_events` -- the scenario's reference segments as stamped
  ``/hand/reference`` targets: each starts at ``start_ns + time_s`` on the hand state clock,
  which the controller honours to the cycle (see :mod:`dlr_hand_control.reference_schedule`),
  so the schedule is the offline runner's;
* :func:`recording_from_topics` -- the received ``/hand/joint_states``, ``/hand/motor_states``,
  ``/hand/motor_current_command`` and ``/hand/controller/state`` messages (serialized bytes)
  as a :class:`~.runner.Recording`, the input of the very metric functions of the offline run.

What the topics do not carry is filled as follows: the switch flags come from changes of the
published mode; ``saturated`` from the command reaching the current limit; the ground-truth
torque on the obstacle (``measured.environment_torque_nm``, fig7d's contact instant) is
recomputed with the plant model from the published joint angle and speed (exact with sensor
noise off, the default); the law output, the dynamic reference correction and the observer's
torque estimate are not published and are NaN.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.controller_state import FIELDS, layout
from dlr_hand_control.experiments.runner import MEASURED, REFERENCE, STATUS, Recording
from dlr_hand_control.experiments.scenarios import (
    JOINT,
    OBSTACLE_DAMPING_NM_S_PER_RAD,
    OBSTACLE_STIFFNESS_NM_PER_RAD,
)
from dlr_hand_control.joint_state_cdr import CdrError, JointStateDecoder
from dlr_hand_sim.plant import DIP_NAMES, JOINT_NAMES, PlantState

if TYPE_CHECKING:
    from collections.abc import Mapping, Sequence

    from dlr_hand_control.control import ControllerConfig
    from dlr_hand_control.experiments.scenarios import Scenario
    from dlr_hand_sim.plant import HandPlant

NS_PER_S = 1_000_000_000
JOINT_STATES = '/hand/joint_states'
MOTOR_STATES = '/hand/motor_states'
COMMANDS = '/hand/motor_current_command'
CONTROLLER_STATE = '/hand/controller/state'
#: The four topics a run is computed from, in this order.
TOPICS: tuple[str, ...] = (JOINT_STATES, MOTOR_STATES, COMMANDS, CONTROLLER_STATE)


class TopicDataError(ValueError):
    """What was received does not make a complete recording (names the topic and the gap)."""


@dataclass(frozen=True)
class ReferenceEvent:
    """One ``/hand/reference`` message of the scenario.

    Attributes:
        start_ns: ``header.stamp``: when the segment starts, on the hand state clock [ns].
        joint: The joint it addresses.
        position_rad: Target angle [rad].
        velocity_rad_s: Target speed [rad/s].
        duration_s: ``time_from_start``: when the target is reached, after ``start_ns`` [s].
    """

    start_ns: int
    joint: str
    position_rad: float
    velocity_rad_s: float
    duration_s: float


def reference_events(scenario: Scenario, start_ns: int = 0) -> tuple[ReferenceEvent, ...]:
    """The scenario's segments as stamped targets; scenario time 0 is ``start_ns``."""
    return tuple(ReferenceEvent(start_ns + round(segment.time_s * NS_PER_S), JOINT,
                                segment.position_rad, segment.velocity_rad_s,
                                segment.duration_s)
                 for segment in scenario.segments)


def cycle_count(scenario: Scenario, dt_s: float) -> int:
    """Control cycles of the run, as the offline runner counts them."""
    return round(scenario.duration_s / dt_s)


def period_ns(rate_hz: float) -> int:
    """The control period [ns] at ``rate_hz`` (hand_sim rounds the same way)."""
    return round(NS_PER_S / rate_hz)


def hand_sim_parameters(scenario: Scenario, *, rate_hz: float, lockstep: bool,
                        joint_names: Sequence[str] = JOINT_NAMES, engine: str = 'auto'
                        ) -> dict[str, object]:
    """hand_sim's parameters for the scenario: mode, rate, engine, start pose, the joint's
    obstacles."""
    start = [scenario.start_angle_rad if name == JOINT else 0.0 for name in joint_names]
    prefix = f'plant.joints.{JOINT}.environment.'
    params: dict[str, object] = {
        'sim_mode': 'lockstep' if lockstep else 'realtime',
        'publish_rate': float(rate_hz),
        'engine': engine,
        'initial_positions': start,
        prefix + 'stiffness_nm_per_rad': OBSTACLE_STIFFNESS_NM_PER_RAD,
        prefix + 'damping_nm_s_per_rad': OBSTACLE_DAMPING_NM_S_PER_RAD,
    }
    if math.isfinite(scenario.lower_obstacle_rad):
        params[prefix + 'lower_obstacle_rad'] = scenario.lower_obstacle_rad
    if math.isfinite(scenario.upper_obstacle_rad):
        params[prefix + 'upper_obstacle_rad'] = scenario.upper_obstacle_rad
    return params


def controller_parameters(scenario: Scenario, *, rate_hz: float, engine: str = 'auto'
                          ) -> dict[str, object]:
    """joint_controller's parameters for the scenario (on top of its params file).

    ``enforce_reference_bounds`` is off because the offline runner applies the scenario's
    segments as given (fig7c's torque steps are 1 ms steps of θ_d); the run over ROS must get
    the same reference. No ``use_sim_time`` in lockstep either: the controller's time is the
    state stamps (it would only take every ``/clock`` message).
    """
    params: dict[str, object] = {
        'engine': engine,
        'nominal_period': period_ns(rate_hz) / NS_PER_S,
        'enforce_reference_bounds': False,
    }
    params.update(scenario.controller_overrides)
    return params


def _format(value: object) -> str:
    if isinstance(value, bool):
        return 'true' if value else 'false'
    if isinstance(value, float):
        return repr(value)
    if isinstance(value, list | tuple):
        return '[' + ','.join(_format(item) for item in value) + ']'
    return str(value)


def ros_arguments(params: Mapping[str, object]) -> list[str]:
    """``['-p', 'name:=value', ...]`` for a node's ``--ros-args``."""
    arguments: list[str] = []
    for name, value in params.items():
        arguments += ['-p', f'{name}:={_format(value)}']
    return arguments


@dataclass(frozen=True)
class TopicReport:
    """What the run's recording was built from.

    Attributes:
        cycles: Cycles in the recording.
        received: Messages received per topic (all, duplicates included).
        missing: Cycles without that topic's message (lockstep: must be 0 everywhere).
        duplicates: Messages with a stamp seen before (lockstep re-publishes).
    """

    cycles: int
    received: dict[str, int]
    missing: dict[str, int]
    duplicates: dict[str, int]

    def as_json(self) -> dict[str, Any]:
        """A JSON-ready dict."""
        return {'cycles': self.cycles, 'received': self.received, 'missing': self.missing,
                'duplicates': self.duplicates}


def _decode_all(blobs: Sequence[bytes], topic: str) -> tuple[np.ndarray, list[Any], int]:
    """Unique stamps (sorted), the decoded message per stamp, and the duplicate count."""
    decoder = JointStateDecoder()
    by_stamp: dict[int, Any] = {}
    duplicates = 0
    for blob in blobs:
        try:
            message = decoder.decode(blob)
        except CdrError as err:
            msg = f'{topic}: undecodable message ({err})'
            raise TopicDataError(msg) from err
        if message.stamp_ns in by_stamp:
            duplicates += 1
        by_stamp[message.stamp_ns] = message
    stamps = np.array(sorted(by_stamp), dtype=np.int64)
    return stamps, [by_stamp[int(stamp)] for stamp in stamps], duplicates


def _columns(messages: list[Any], field: str, names: Sequence[str], topic: str
             ) -> np.ndarray:
    """(messages, len(names)) values of ``field`` for ``names`` (by name, per message layout)."""
    out = np.empty((len(messages), len(names)))
    order_cache: dict[tuple[str, ...], np.ndarray] = {}
    for row, message in enumerate(messages):
        order = order_cache.get(message.names)
        if order is None:
            index = {name: i for i, name in enumerate(message.names)}
            missing = [name for name in names if name not in index]
            if missing:
                msg = f'{topic}: message lacks {missing[:3]}'
                raise TopicDataError(msg)
            order = np.array([index[name] for name in names], dtype=np.intp)
            order_cache[message.names] = order
        values = getattr(message, field)
        if values.size != len(message.names):
            msg = f'{topic}: {values.size} {field} values for {len(message.names)} names'
            raise TopicDataError(msg)
        out[row] = values[order]
    return out


def recording_from_topics(
    scenario: Scenario,
    config: ControllerConfig,
    plant: HandPlant,
    received: Mapping[str, Sequence[bytes]],
    *,
    start_ns: int,
    dt_s: float,
    lockstep: bool,
) -> tuple[Recording, TopicReport]:
    """Build the offline runner's :class:`~.runner.Recording` from the received messages.

    Cycle k is the hand state stamped ``start_ns + k·period`` (lockstep) or the k-th state
    stamped at or after ``start_ns`` (realtime), with the controller's command and state of
    the same stamp. In realtime a state the controller did not answer takes its previous
    answer (the command hand_sim held).

    Args:
        scenario: The experiment.
        config: The controller configuration the node ran with.
        plant: The plant with the scenario's environment (for the obstacle ground truth).
        received: Serialized messages per topic of :data:`TOPICS`.
        start_ns: Stamp of scenario time 0 [ns].
        dt_s: The control period [s].
        lockstep: Whether stamps are exact multiples of the period (simulation time).

    Raises:
        TopicDataError: A topic is missing, undecodable, or (lockstep) lacks a cycle.
    """
    names = tuple(config.joint_names)
    steps = cycle_count(scenario, dt_s)
    step_ns = round(dt_s * NS_PER_S)
    decoded = {}
    duplicates = {}
    for topic in TOPICS:
        if not received.get(topic):
            msg = f'no message received on {topic}'
            raise TopicDataError(msg)
        stamps, messages, duplicates[topic] = _decode_all(received[topic], topic)
        decoded[topic] = (stamps, messages)
    joint_stamps, _ = decoded[JOINT_STATES]
    if lockstep:
        cycle_stamps = start_ns + step_ns * np.arange(steps, dtype=np.int64)
    else:
        cycle_stamps = joint_stamps[joint_stamps >= start_ns][:steps]
        if cycle_stamps.size < steps:
            msg = (f'{JOINT_STATES}: {cycle_stamps.size} states after the start, '
                   f'{steps} needed')
            raise TopicDataError(msg)
    picked: dict[str, list[Any]] = {}
    missing: dict[str, int] = {}
    for topic in TOPICS:
        stamps, messages = decoded[topic]
        position = np.searchsorted(stamps, cycle_stamps, side='right') - 1
        exact = (position >= 0) & (stamps[np.maximum(position, 0)] == cycle_stamps)
        missing[topic] = int(steps - exact.sum())
        if lockstep or topic in (JOINT_STATES, MOTOR_STATES):
            if missing[topic]:
                first = int(np.flatnonzero(~exact)[0])
                msg = (f'{topic}: {missing[topic]} of {steps} cycles missing (first at cycle '
                       f'{first}, stamp {int(cycle_stamps[first])} ns)')
                raise TopicDataError(msg)
        elif np.any(position < 0):
            msg = f'{topic}: no answer before the first cycle of the run'
            raise TopicDataError(msg)
        picked[topic] = [messages[int(i)] for i in position]
    signals = _signals(names, picked, plant, cycle_stamps,
                       float(config.arrays.current_limit_a[names.index(JOINT)]))
    time_s = (np.arange(steps, dtype=np.float64) * dt_s if lockstep
              else (cycle_stamps - start_ns).astype(np.float64) / NS_PER_S)
    index = names.index(JOINT)
    recording = Recording(
        scenario=scenario, joint_names=names, joint_index=index, dt_s=dt_s, time_s=time_s,
        stamp_ns=cycle_stamps - start_ns, signals=signals,
        backlash_rad=float(plant.params.transmission.backlash_rad[index]),
        current_limit_a=float(config.arrays.current_limit_a[index]), config=config)
    report = TopicReport(cycles=steps,
                         received={topic: len(received[topic]) for topic in TOPICS},
                         missing=missing, duplicates=duplicates)
    return recording, report


def _signals(names: tuple[str, ...], picked: Mapping[str, list[Any]], plant: HandPlant,
             stamps: np.ndarray, current_limit_a: float) -> dict[str, np.ndarray]:
    joints, motors = picked[JOINT_STATES], picked[MOTOR_STATES]
    steps, count = len(joints), len(names)
    signals: dict[str, np.ndarray] = {
        'measured.joint_angle_rad': _columns(joints, 'position', names, JOINT_STATES),
        'measured.joint_velocity_rad_s': _columns(joints, 'velocity', names, JOINT_STATES),
        'measured.joint_torque_nm': _columns(joints, 'effort', names, JOINT_STATES),
        'measured.motor_angle_rad': _columns(motors, 'position', names, MOTOR_STATES),
        'measured.motor_velocity_rad_s': _columns(motors, 'velocity', names, MOTOR_STATES),
        'measured.motor_current_a': _columns(motors, 'effort', names, MOTOR_STATES),
    }
    dips = [dip for dip in DIP_NAMES if dip.replace('_dip', '_pip') in names]
    signals['measured.dip_angle_rad'] = _columns(joints, 'position', dips, JOINT_STATES)
    signals['measured.environment_torque_nm'] = _environment_torque(
        plant, signals['measured.joint_angle_rad'], signals['measured.joint_velocity_rad_s'],
        stamps)
    command = _columns(picked[COMMANDS], 'effort', names, COMMANDS)
    state = _state_columns(picked[CONTROLLER_STATE], names)
    mode = np.rint(state['mode']).astype(np.int8)
    switched = np.zeros((steps, count), dtype=bool)
    switched[1:] = mode[1:] != mode[:-1]
    nan = np.full((steps, count), np.nan)
    signals.update({
        'reference.position_rad': state['theta_d'],
        'reference.velocity_rad_s': state['theta_dot_d'],
        'reference.acceleration_rad_s2': nan.copy(),
        'reference.effort_nm': nan.copy(),
        'status.mode': mode,
        'status.target_rad': state['theta_d'],
        'status.target_velocity_rad_s': state['theta_dot_d'],
        'status.desired_torque_nm': state['tau_d'],
        'status.surface': state['s'],
        'status.current_command_a': command,
        'status.law_current_a': nan.copy(),
        'status.correction_rad': nan.copy(),
        'status.contact_torque_nm': nan.copy(),
        'status.saturated': np.abs(command) >= current_limit_a * (1.0 - 1e-12),
        'status.switched': switched,
        'status.fault': np.zeros((steps, count), dtype=np.int8),
    })
    expected = {f'measured.{name}' for name in MEASURED} | {f'reference.{name}' for name in
                                                             REFERENCE} | {
        f'status.{name}' for name in STATUS}
    assert expected <= set(signals), sorted(expected - set(signals))
    return signals


def _state_columns(messages: list[Any], names: tuple[str, ...]) -> dict[str, np.ndarray]:
    """Per field of :data:`~dlr_hand_control.controller_state.FIELDS`: (messages, joints)."""
    out = {field: np.empty((len(messages), len(names))) for field in FIELDS}
    for row, message in enumerate(messages):
        joints, table = layout(message.names)
        index = {joint: i for i, joint in enumerate(joints)}
        try:
            rows = [index[name] for name in names]
        except KeyError as err:
            msg = f'{CONTROLLER_STATE}: no state for joint {err.args[0]!r}'
            raise TopicDataError(msg) from err
        values = message.position[table[rows]]  # (joints, fields)
        for column, field in enumerate(FIELDS):
            out[field][row] = values[:, column]
    return out


def _environment_torque(plant: HandPlant, angle_rad: np.ndarray, velocity_rad_s: np.ndarray,
                        stamps: np.ndarray) -> np.ndarray:
    """The plant's ground truth torque on the obstacles, from the joint angle and speed."""
    count = angle_rad.shape[1]
    zeros = np.zeros(count)
    out = np.empty_like(angle_rad)
    for k in range(angle_rad.shape[0]):
        state = PlantState(time_ns=int(stamps[k]), step_count=k, current_a=zeros,
                           motor_angle_rad=angle_rad[k], motor_velocity_rad_s=velocity_rad_s[k],
                           joint_angle_rad=angle_rad[k], joint_velocity_rad_s=velocity_rad_s[k])
        out[k] = plant.measure(state).environment_torque_nm
    return out
