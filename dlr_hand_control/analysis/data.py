"""Loading a hand recording into per-joint numpy tracks (ROS-free).

The topics and their encoding (docs/bags.md):

* ``/hand/joint_states`` (JointState): position = joint PSD angle [rad], velocity [rad/s],
  effort = joint torque sensor [N·m]; 12 actuated joints plus the coupled ``<finger>_dip``.
* ``/hand/motor_states`` (JointState): position = motor Hall angle as joint angle [rad],
  velocity [rad/s], effort = motor current [A].
* ``/hand/motor_current_command`` (JointState): effort = commanded current [A].
* ``/hand/reference`` (JointTrajectory): the (last) point's positions [rad], velocities,
  accelerations, optional effort = desired torque [N·m], time_from_start.
* ``/hand/controller/state`` (JointState, names ``<joint>/<field>``, see
  ``dlr_hand_control.controller_state``): mode, θ_d, θ̇_d, τ_d, s, u.

Times are ``header.stamp`` [ns] (simulation time in lockstep and offline runs). A message with
a zero stamp (a JointTrajectory meaning "now") gets its log time mapped onto the stamp time
base of ``/hand/joint_states``. Several publishers on one topic (one controller per finger) are
merged by joint name.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, NamedTuple

import numpy as np

from dlr_hand_control import controller_state
from dlr_hand_control.bag.errors import BagError, BagMissingError
from dlr_hand_control.bag.reader import BagReader
from dlr_hand_control.bag.scan import McapScanner
from dlr_hand_sim.plant.joints import DIP_NAMES, JOINT_NAMES

from .cdr import JointStateDecoder, JointStateGroup, TrajectoryDecoder, TrajectoryGroup

if TYPE_CHECKING:
    from collections.abc import Callable, Collection, Mapping, Sequence

JOINT_STATES = '/hand/joint_states'
MOTOR_STATES = '/hand/motor_states'
CURRENT_COMMAND = '/hand/motor_current_command'
REFERENCE = '/hand/reference'
CONTROLLER_STATE = '/hand/controller/state'
ANALYSED_TOPICS: tuple[str, ...] = (JOINT_STATES, MOTOR_STATES, CURRENT_COMMAND, REFERENCE,
                                    CONTROLLER_STATE)

#: What each topic is needed for, for the message about a missing topic.
TOPIC_PURPOSE = {
    JOINT_STATES: 'joint angle and torque: every metric',
    MOTOR_STATES: 'motor angle: hysteresis plot (Fig. 7a/b)',
    CURRENT_COMMAND: 'commanded current: saturation time when the controller state is missing',
    REFERENCE: 'reference targets: step settling time and overshoot',
    CONTROLLER_STATE: 'mode, θ_d, τ_d, s, u: tracking, contact, chattering, saturation, '
                      'impedance metrics',
}


class JointTrack(NamedTuple):
    """One joint's samples from a JointState topic, in stamp order (SI units of the topic)."""

    t_ns: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    effort: np.ndarray


class ReferenceTrack(NamedTuple):
    """One joint's reference targets from ``/hand/reference``."""

    t_ns: np.ndarray
    position_rad: np.ndarray
    velocity_rad_s: np.ndarray
    acceleration_rad_s2: np.ndarray
    torque_nm: np.ndarray
    """Desired torque (NaN where the message carried none)."""
    time_from_start_ns: np.ndarray


class ControllerTrack(NamedTuple):
    """One joint's controller state samples."""

    t_ns: np.ndarray
    mode: np.ndarray
    theta_d_rad: np.ndarray
    theta_dot_d_rad_s: np.ndarray
    tau_d_nm: np.ndarray
    s: np.ndarray
    u_a: np.ndarray


@dataclass(frozen=True)
class HandData:
    """Everything the analysis reads from a bag, per topic and joint."""

    path: Path
    joints: tuple[str, ...]
    """Joints with joint-state or controller data (the analysis selection if one was given)."""
    joint_states: Mapping[str, JointTrack]
    motor_states: Mapping[str, JointTrack]
    commands: Mapping[str, JointTrack]
    reference: Mapping[str, ReferenceTrack]
    controller: Mapping[str, ControllerTrack]
    t0_ns: int
    """Time origin of reports and plots: the first joint-state (or controller) stamp."""
    counts: Mapping[str, int]
    """Messages decoded per analysed topic."""
    problems: tuple[str, ...] = ()
    """What is missing or could not be read, one line each."""
    custom_data: Mapping[str, str] = field(default_factory=dict)
    """``custom_data`` of metadata.yaml (e.g. desired K_d, B_d written by an experiment)."""

    @property
    def message_count(self) -> int:
        """Messages decoded over all analysed topics."""
        return sum(self.counts.values())


def _joined(pieces: Sequence[tuple[np.ndarray, ...]]) -> list[np.ndarray]:
    """Columns of several groups joined and ordered by their first column (time)."""
    if len(pieces) == 1:
        columns = list(pieces[0])
    else:
        columns = [np.concatenate(c) for c in zip(*pieces, strict=True)]
    t = columns[0]
    if t.size > 1 and not bool(np.all(t[1:] >= t[:-1])):
        order = np.argsort(t, kind='stable')
        columns = [c[order] for c in columns]
    return columns


def _merge_joint_groups(groups: Sequence[JointStateGroup],
                        wanted: Collection[str] | None) -> dict[str, JointTrack]:
    parts: dict[str, list[tuple[np.ndarray, ...]]] = {}
    for group in groups:
        for column, name in enumerate(group.names):
            if wanted is not None and name not in wanted:
                continue
            parts.setdefault(name, []).append((group.stamp_ns, group.position[:, column],
                                               group.velocity[:, column],
                                               group.effort[:, column]))
    return {name: JointTrack(*_joined(pieces)) for name, pieces in parts.items()}


def _merge_controller(groups: Sequence[JointStateGroup], wanted: Collection[str] | None,
                      problems: list[str]) -> dict[str, ControllerTrack]:
    parts: dict[str, list[tuple[np.ndarray, ...]]] = {}
    for group in groups:
        try:
            rows = controller_state.decode_rows(group.names, group.position)
        except ValueError as err:
            problems.append(f'{CONTROLLER_STATE}: {len(group.stamp_ns)} messages not '
                            f'decodable: {err}')
            continue
        for column, joint in enumerate(rows.joints):
            if wanted is not None and joint not in wanted:
                continue
            parts.setdefault(joint, []).append((
                group.stamp_ns, rows.mode[:, column], rows.theta_d_rad[:, column],
                rows.theta_dot_d_rad_s[:, column], rows.tau_d_nm[:, column],
                rows.s[:, column], rows.u_a[:, column]))
    return {joint: ControllerTrack(*_joined(pieces)) for joint, pieces in parts.items()}


def _merge_reference(groups: Sequence[TrajectoryGroup], wanted: Collection[str] | None,
                     to_stamp: Callable[[np.ndarray], np.ndarray]) -> dict[str, ReferenceTrack]:
    parts: dict[str, list[tuple[np.ndarray, ...]]] = {}
    for group in groups:
        t = np.where(group.stamp_ns != 0, group.stamp_ns, to_stamp(group.log_time_ns))
        for column, joint in enumerate(group.names):
            if wanted is not None and joint not in wanted:
                continue
            parts.setdefault(joint, []).append((
                t, group.positions[:, column], group.velocities[:, column],
                group.accelerations[:, column], group.effort[:, column],
                group.time_from_start_ns))
    return {joint: ReferenceTrack(*_joined(pieces)) for joint, pieces in parts.items()}


def _log_to_stamp(groups: Sequence[JointStateGroup]) -> Callable[[np.ndarray], np.ndarray]:
    """Map log times onto the joint-state stamp time base (identity without joint states)."""
    if not groups:
        return lambda log: log
    log = np.concatenate([g.log_time_ns for g in groups])
    stamp = np.concatenate([g.stamp_ns for g in groups])
    order = np.argsort(log, kind='stable')
    log, stamp = log[order].astype(np.float64), stamp[order].astype(np.float64)

    def to_stamp(values: np.ndarray) -> np.ndarray:
        mapped: np.ndarray = np.interp(values.astype(np.float64), log, stamp).astype(np.int64)
        return mapped

    return to_stamp


def _joint_order(names: Collection[str]) -> tuple[str, ...]:
    known = [n for n in JOINT_NAMES if n in names]
    return tuple(known + sorted(n for n in names if n not in JOINT_NAMES))


def load_hand_data(
    path: Path | str,
    *,
    joints: Collection[str] | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> HandData:
    """Read the analysed topics of a bag into per-joint tracks.

    A bag without ``metadata.yaml`` or with a truncated file is read up to its last complete
    chunk; missing topics and unreadable parts are listed in :attr:`HandData.problems`.

    Args:
        path: Bag directory (or one ``.mcap`` file).
        joints: Keep only these joints (default: all).
        progress: Called with (bytes done, bytes total) while reading.

    Raises:
        BagMissingError: The bag does not exist.
        BagCorruptError: It holds no MCAP file.
    """
    path = Path(path)
    if not path.exists():
        msg = f'bag {path} does not exist'
        raise BagMissingError(msg)
    problems: list[str] = []
    metadata_counts: dict[str, int] | None = None
    custom: dict[str, str] = {}
    if path.is_dir():
        try:
            with BagReader(path) as reader:
                metadata_counts = {n: t.message_count for n, t in reader.info.topics.items()}
                custom = dict(reader.info.custom_data)
        except BagError as err:
            problems.append(f'{err}; analysing the readable part')
    wanted = None if joints is None else set(joints)
    decoders: dict[str, JointStateDecoder | TrajectoryDecoder] = {
        topic: TrajectoryDecoder() if topic == REFERENCE else JointStateDecoder()
        for topic in ANALYSED_TOPICS
    }
    scanner = McapScanner(path, topics=ANALYSED_TOPICS, progress=progress)
    for block in scanner.blocks():
        decoders[block.topic].add_block(block)
    report = scanner.report
    problems.extend(report.problems)
    counts = {topic: decoder.count for topic, decoder in decoders.items()}
    for topic, decoder in decoders.items():
        if decoder.rejected:
            problems.append(f'{topic}: {decoder.rejected} messages not decodable '
                            f'({decoder.first_error})')
        if topic not in report.channels:
            problems.append(f'{topic} is missing (needed for {TOPIC_PURPOSE[topic]})')
        elif metadata_counts is not None and not report.truncated:
            expected = metadata_counts.get(topic)
            if expected is not None and expected != report.messages.get(topic, 0):
                problems.append(f'{topic}: metadata.yaml says {expected} messages, the files '
                                f'hold {report.messages.get(topic, 0)}')
    joint_decoder = decoders[JOINT_STATES]
    motor_decoder = decoders[MOTOR_STATES]
    command_decoder = decoders[CURRENT_COMMAND]
    controller_decoder = decoders[CONTROLLER_STATE]
    reference_decoder = decoders[REFERENCE]
    assert isinstance(joint_decoder, JointStateDecoder)
    assert isinstance(motor_decoder, JointStateDecoder)
    assert isinstance(command_decoder, JointStateDecoder)
    assert isinstance(controller_decoder, JointStateDecoder)
    assert isinstance(reference_decoder, TrajectoryDecoder)
    joint_groups = joint_decoder.groups()
    joint_states = _merge_joint_groups(joint_groups, wanted)
    controller = _merge_controller(controller_decoder.groups(), wanted, problems)
    reference = _merge_reference(reference_decoder.groups(), wanted,
                                 _log_to_stamp(joint_groups))
    names = set(joint_states) | set(controller)
    if wanted is not None:
        absent = sorted(wanted - names)
        if absent:
            problems.append(f'no data for joint(s) {", ".join(absent)}')
    analysed = _joint_order([n for n in names if n not in DIP_NAMES])
    times = [t.t_ns for t in joint_states.values()] + [t.t_ns for t in controller.values()]
    starts = [int(t[0]) for t in times if t.size]
    return HandData(
        path=path,
        joints=analysed,
        joint_states=joint_states,
        motor_states=_merge_joint_groups(motor_decoder.groups(), wanted),
        commands=_merge_joint_groups(command_decoder.groups(), wanted),
        reference=reference,
        controller=controller,
        t0_ns=min(starts) if starts else 0,
        counts=counts,
        problems=tuple(problems),
        custom_data=custom,
    )
