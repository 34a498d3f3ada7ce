"""ROS-free message plumbing of the controller node: names to indices, references, samples.

The node hands plain sequences taken from ``sensor_msgs/JointState`` and
``trajectory_msgs/JointTrajectory`` to these functions, so validation and packing into numpy
arrays are unit-tested without rclpy.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import StrEnum
from typing import TYPE_CHECKING, Any, NamedTuple, TypeVar

import numpy as np

from dlr_hand_sim.plant.joints import DIP_NAMES, JOINT_NAMES, joint_kind
from dlr_hand_sim.plant.params import DEFAULT_LIMITS_RAD

if TYPE_CHECKING:
    from collections.abc import Callable, Sequence

FloatArray = np.ndarray[Any, np.dtype[np.float64]]
IntArray = np.ndarray[Any, np.dtype[np.intp]]

_KNOWN_NAMES = frozenset(JOINT_NAMES) | frozenset(DIP_NAMES)
_ACTUATED_NAMES = frozenset(JOINT_NAMES)


class Rejection(StrEnum):
    """Why an incoming message was not used (counted per reason in /diagnostics)."""

    EMPTY = 'empty'
    LENGTH = 'length_mismatch'
    DUPLICATE = 'duplicate_name'
    UNKNOWN = 'unknown_name'
    NON_FINITE = 'non_finite'
    OUT_OF_RANGE = 'out_of_range'
    MISSING = 'missing_joint'
    TIME = 'bad_time'
    MALFORMED = 'malformed'          #: bytes that are not a JointState (raw subscriptions)
    DISABLED = 'controller_disabled'  #: a reference while disabled or stopping (not queued)


class Rejected(NamedTuple):
    """A rejected message: the reason and a one-line explanation for the log."""

    reason: Rejection
    detail: str


def joint_limits_rad(joints: Sequence[str]) -> tuple[FloatArray, FloatArray]:
    """Lower and upper joint limits [rad] of the hand's joints (as configured in hand_sim)."""
    lower = np.array([DEFAULT_LIMITS_RAD[joint_kind(_base(name))][0] for name in joints])
    upper = np.array([DEFAULT_LIMITS_RAD[joint_kind(_base(name))][1] for name in joints])
    return lower, upper


def _base(name: str) -> str:
    if name.startswith('hand') and '_' in name and name.split('_', 1)[0][4:].isdigit():
        return name.split('_', 1)[1]
    return name


def is_known_name(name: str) -> bool:
    """True for the hand's actuated and coupled joints (also of a second, third hand …)."""
    return _base(name) in _KNOWN_NAMES


def is_actuated_name(name: str) -> bool:
    """True for the hand's 12 actuated joints (also of a second, third hand …), not the DIPs."""
    return _base(name) in _ACTUATED_NAMES


@dataclass
class NameIndex:
    """Maps the ``name`` list of incoming messages onto our joint order, with a cache.

    Messages from one publisher carry the same names every time, so the mapping is computed
    once per distinct name tuple.
    """

    joints: tuple[str, ...]

    def __post_init__(self) -> None:
        self._position = {name: index for index, name in enumerate(self.joints)}
        self._cache: dict[tuple[str, ...], tuple[IntArray, IntArray] | Rejected] = {}
        self._orders: dict[tuple[str, ...], IntArray | Rejected] = {}

    def map(self, names: Sequence[str]) -> tuple[IntArray, IntArray] | Rejected:
        """(our indices, message indices) of the names we control, or why the names are bad.

        Names of the hand that belong to other controllers are ignored; names that are not
        joints of the hand, and duplicates, reject the message.
        """
        return _memoised(self._cache, tuple(names), self._compute)

    def order(self, names: Sequence[str]) -> IntArray | Rejected:
        """For each of our joints, in our order, its index in ``names`` (all are required),
        or why the names are bad; cached like :meth:`map` (a state arrives every cycle)."""
        return _memoised(self._orders, tuple(names), self._compute_order)

    def _compute_order(self, names: tuple[str, ...]) -> IntArray | Rejected:
        mapped = self.map(names)
        if isinstance(mapped, Rejected):
            return mapped
        ours, theirs = mapped
        if ours.size != len(self.joints):
            missing = sorted(set(self.joints) - set(names))
            return Rejected(Rejection.MISSING, f'state lacks joints {missing[:3]}')
        order = np.empty(len(self.joints), dtype=np.intp)
        order[ours] = theirs
        return order

    def _compute(self, names: tuple[str, ...]) -> tuple[IntArray, IntArray] | Rejected:
        if len(set(names)) != len(names):
            duplicate = next(name for name in names if names.count(name) > 1)
            return Rejected(Rejection.DUPLICATE, f'joint {duplicate!r} appears twice')
        unknown = [name for name in names if not is_known_name(name)]
        if unknown:
            return Rejected(Rejection.UNKNOWN, f'unknown joint names {unknown[:3]}')
        ours = [(self._position[name], index) for index, name in enumerate(names)
                if name in self._position]
        ours_index = np.array([pair[0] for pair in ours], dtype=np.intp)
        message_index = np.array([pair[1] for pair in ours], dtype=np.intp)
        return ours_index, message_index


_Value = TypeVar('_Value')


def _memoised(cache: dict[tuple[str, ...], _Value], key: tuple[str, ...],
              compute: Callable[[tuple[str, ...]], _Value]) -> _Value:
    """``cache[key]``, computed on a miss; at most 64 entries are kept (one per publisher)."""
    cached = cache.get(key)
    if cached is None:
        cached = compute(key)
        if len(cache) < 64:
            cache[key] = cached
    return cached


class ReferenceUpdate(NamedTuple):
    """Targets for some of our joints from one ``/hand/reference`` message."""

    mask: np.ndarray[Any, np.dtype[np.bool_]]  # (n,) joints addressed
    position_rad: FloatArray                    # (n,) meaningful where mask
    velocity_rad_s: FloatArray
    acceleration_rad_s2: FloatArray
    effort_nm: FloatArray
    duration_s: float


def parse_reference(
    index: NameIndex,
    names: Sequence[str],
    positions: Sequence[float],
    velocities: Sequence[float],
    accelerations: Sequence[float],
    efforts: Sequence[float],
    duration_s: float,
    limits: tuple[FloatArray, FloatArray],
    *,
    max_effort_nm: float = 1.0,
) -> ReferenceUpdate | Rejected | None:
    """Validate one trajectory point and return the targets of our joints.

    Velocities, accelerations and efforts may be empty (meaning 0); otherwise every array must
    have one entry per name. Returns None when the message addresses none of our joints.
    """
    count = len(names)
    if count == 0 or len(positions) == 0:
        return Rejected(Rejection.EMPTY, 'no joint names or no positions')
    for label, values in (('positions', positions), ('velocities', velocities),
                          ('accelerations', accelerations), ('effort', efforts)):
        if len(values) not in ((0, count) if label != 'positions' else (count,)):
            return Rejected(Rejection.LENGTH,
                            f'{len(values)} {label} for {count} joint names')
    if not (math.isfinite(duration_s) and duration_s >= 0.0):
        return Rejected(Rejection.TIME, f'time_from_start {duration_s!r} s is not >= 0')
    mapped = index.map(names)
    if isinstance(mapped, Rejected):
        return mapped
    ours, theirs = mapped
    if ours.size == 0:
        return None
    fields = [_take(values, theirs) for values in (positions, velocities, accelerations,
                                                   efforts)]
    if not all(np.all(np.isfinite(field)) for field in fields):
        return Rejected(Rejection.NON_FINITE, 'NaN or Inf in the reference')
    lower, upper = limits
    position = fields[0]
    outside = (position < lower[ours]) | (position > upper[ours])
    if outside.any():
        joint = index.joints[int(ours[np.flatnonzero(outside)[0]])]
        return Rejected(Rejection.OUT_OF_RANGE,
                        f'{joint} target {math.degrees(position[outside][0]):.1f}° is outside '
                        'its limits')
    if np.any(np.abs(fields[3]) > max_effort_nm):
        return Rejected(Rejection.OUT_OF_RANGE,
                        f'desired torque beyond ±{max_effort_nm:g} N·m')
    joint_count = len(index.joints)
    mask = np.zeros(joint_count, dtype=bool)
    mask[ours] = True
    scattered = []
    for field in fields:
        full = np.zeros(joint_count)
        full[ours] = field
        scattered.append(full)
    return ReferenceUpdate(mask, *scattered, duration_s=duration_s)


def _take(values: Sequence[float], indices: IntArray) -> FloatArray:
    if len(values) == 0:
        return np.zeros(indices.size)
    array = np.asarray(values, dtype=np.float64)
    result: FloatArray = array[indices]
    return result


class SampleFields(NamedTuple):
    """Three JointState arrays of our joints in our order (position, velocity, effort)."""

    position: FloatArray
    velocity: FloatArray
    effort: FloatArray


def gather_state(
    index: NameIndex,
    names: Sequence[str],
    positions: Sequence[float],
    velocities: Sequence[float],
    efforts: Sequence[float],
) -> SampleFields | Rejected:
    """Our joints' entries of a JointState, all required and finite-checked by the caller."""
    order = index.order(names)
    if isinstance(order, Rejected):
        return order
    count = len(names)
    if not (len(positions) == len(velocities) == len(efforts) == count):
        return Rejected(Rejection.LENGTH, 'position/velocity/effort lengths differ from names')
    return SampleFields(
        np.asarray(positions, dtype=np.float64)[order],
        np.asarray(velocities, dtype=np.float64)[order],
        np.asarray(efforts, dtype=np.float64)[order],
    )
