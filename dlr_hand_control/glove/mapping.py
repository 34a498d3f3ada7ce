"""Glove sensors -> the 12 actuated hand joints: a sparse mapping matrix plus an offset.

``q_hand = M @ s + b`` with ``s`` the calibrated sensor values (profile order), ``M`` a
12 x n_sensors matrix and ``b`` the offsets. Each hand joint is one row, written sparsely::

    index_pip: {sensors: [index_pip, index_dip], weights: [0.7, 0.3], offset_rad: 0.0}

A row with several sensors is a coupling (the thumb's abduction mixes the glove's thumb
abduction and thumb roll; the hand's PIP drives its DIP through the tendons, so the glove's DIP
informs the PIP target). Glove sensors that appear in no row (pinky, palm arch, wrist) are
ignored. Every hand joint must have a row; a joint without a glove counterpart gets
``sensors: []`` and its offset, so holding it still is an explicit choice.

Then :class:`JointLimits` clamps to the hand's joint range (pip -5..110 deg, mcp -10..90 deg,
abd -30..30 deg by default, as the plant uses), minus a margin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np

from dlr_hand_control.glove.errors import GloveError
from dlr_hand_control.glove.profile import SensorKind
from dlr_hand_sim.plant.joints import JOINT_NAMES, joint_kind

if TYPE_CHECKING:
    from collections.abc import Callable, Mapping, Sequence

    from numpy.typing import NDArray

    from dlr_hand_control.glove.profile import GloveProfile
    from dlr_hand_control.glove.yamlio import YamlDoc

#: Hand joint range by joint kind [deg], the plant's limits (issue 2; ``config/hand_sim.yaml``).
DEFAULT_LIMITS_DEG: Mapping[str, tuple[float, float]] = {
    'abd': (-30.0, 30.0),
    'mcp': (-10.0, 90.0),
    'pip': (-5.0, 110.0),
}


@dataclass(frozen=True)
class MappingRow:
    """How one hand joint is computed: ``sum(weights[i] * s[sensors[i]]) + offset_rad``."""

    joint: str
    sensors: tuple[str, ...]
    weights: tuple[float, ...]
    offset_rad: float = 0.0

    def __post_init__(self) -> None:
        if len(self.sensors) != len(self.weights):
            msg = (f'weights: {len(self.weights)} weight(s) for {len(self.sensors)} sensor(s); '
                   'need one weight per sensor')
            raise GloveError(msg)
        if len(set(self.sensors)) != len(self.sensors):
            msg = f'sensors: a sensor is listed twice in {list(self.sensors)}'
            raise GloveError(msg)
        if not all(math.isfinite(weight) for weight in self.weights):
            msg = f'weights: must be finite (got {list(self.weights)})'
            raise GloveError(msg)
        if not math.isfinite(self.offset_rad) or abs(self.offset_rad) > math.pi:
            msg = f'offset_rad: must be finite and within ±pi (got {self.offset_rad})'
            raise GloveError(msg)


@dataclass(frozen=True, eq=False)
class HandMapping:
    """The dense mapping: ``matrix`` (n_joints x n_sensors) and ``offset_rad`` (n_joints)."""

    joint_names: tuple[str, ...]
    sensor_names: tuple[str, ...]
    matrix: NDArray[np.float64]
    offset_rad: NDArray[np.float64]

    def __post_init__(self) -> None:
        shape = (len(self.joint_names), len(self.sensor_names))
        if self.matrix.shape != shape or self.offset_rad.shape != (shape[0],):
            msg = f'matrix: shape {self.matrix.shape} does not match {shape}'
            raise GloveError(msg)
        self.matrix.setflags(write=False)
        self.offset_rad.setflags(write=False)

    def apply(self, sensors: NDArray[np.float64]) -> NDArray[np.float64]:
        """Hand joint targets [rad] from calibrated sensor values (profile order)."""
        return self.matrix @ sensors + self.offset_rad

    @classmethod
    def from_rows(
        cls,
        rows: Mapping[str, MappingRow],
        profile: GloveProfile,
        *,
        joint_names: Sequence[str] = JOINT_NAMES,
        where: Callable[[str, str], str] | None = None,
    ) -> HandMapping:
        """Build the matrix from sparse rows and check them against the profile.

        Args:
            rows: one row per hand joint, keyed by joint name.
            profile: the glove profile the sensor names refer to.
            joint_names: the hand joints, in output order.
            where: ``where(joint, item)`` names the place of a row in messages (a file line
                or a parameter name); default ``mapping.<joint>.<item>``.

        Raises:
            GloveError: a joint is missing or unknown, a sensor is not in the profile, or a
                torque sensor is mapped to a joint position.
        """

        def place(joint: str, item: str = '') -> str:
            if where is not None:
                return where(joint, item)
            return '.'.join(part for part in ('mapping', joint, item) if part)

        joints = tuple(joint_names)
        unknown = [joint for joint in rows if joint not in joints]
        if unknown:
            msg = (f'{place(unknown[0])}: {unknown[0]!r} is not a hand joint '
                   f'(expected one of {", ".join(joints)})')
            raise GloveError(msg)
        matrix = np.zeros((len(joints), profile.size))
        offset = np.zeros(len(joints))
        for row_index, joint in enumerate(joints):
            row = rows.get(joint)
            if row is None:
                continue
            for sensor_name, weight in zip(row.sensors, row.weights, strict=True):
                if not profile.has_sensor(sensor_name):
                    msg = (f'{place(joint, "sensors")}: {sensor_name!r} is not a sensor of '
                           f'glove profile {profile.name!r} ({profile.source})')
                    raise GloveError(msg)
                column = profile.index(sensor_name)
                if profile.sensors[column].kind == SensorKind.TORQUE:
                    msg = (f'{place(joint, "sensors")}: {sensor_name!r} is a torque sensor '
                           '[N·m]; it cannot drive a joint position (it is passed as effort)')
                    raise GloveError(msg)
                matrix[row_index, column] = weight
            offset[row_index] = row.offset_rad
        missing = [joint for joint in joints if joint not in rows]
        if missing:
            msg = (f'{where_missing(place)}: no mapping row for hand joint(s) '
                   f'{", ".join(missing)} of glove profile {profile.name!r}; give each its '
                   'sensors and weights, or only an offset_rad to hold it still')
            raise GloveError(msg)
        return cls(joint_names=joints, sensor_names=profile.sensor_names, matrix=matrix,
                   offset_rad=offset)


def where_missing(place: Callable[[str, str], str]) -> str:
    """The place of the whole mapping (for a missing row): ``place`` of the parent key."""
    return place('', '').rstrip('.')


def row_from_values(joint: str, sensors: Any, weights: Any, offset_rad: Any) -> MappingRow:
    """Build a :class:`MappingRow` from loosely typed values (YAML, ROS parameters)."""
    if not isinstance(sensors, list | tuple) or not all(isinstance(s, str) for s in sensors):
        msg = f'sensors: must be a list of sensor names (got {sensors!r})'
        raise GloveError(msg)
    if not isinstance(weights, list | tuple) or not all(
            isinstance(w, int | float) and not isinstance(w, bool) for w in weights):
        msg = f'weights: must be a list of numbers (got {weights!r})'
        raise GloveError(msg)
    if isinstance(offset_rad, bool) or not isinstance(offset_rad, int | float):
        msg = f'offset_rad: must be a number (got {offset_rad!r})'
        raise GloveError(msg)
    return MappingRow(joint=joint, sensors=tuple(sensors),
                      weights=tuple(float(w) for w in weights), offset_rad=float(offset_rad))


def rows_from_yaml(doc: YamlDoc, key: tuple[str | int, ...], raw: Any) -> dict[str, MappingRow]:
    """Parse a ``mapping:`` section of a YAML file; errors name file, line and key."""
    if not isinstance(raw, dict):
        raise doc.error(key, 'must be a mapping of hand joint -> {sensors, weights, offset_rad}')
    rows: dict[str, MappingRow] = {}
    for joint, body in raw.items():
        row_key = (*key, joint)
        if not isinstance(body, dict):
            raise doc.error(row_key, 'must be a mapping with sensors, weights, offset_rad')
        for item in body:
            if item not in ('sensors', 'weights', 'offset_rad'):
                raise doc.error((*row_key, item), 'unknown key (allowed: offset_rad, sensors, '
                                'weights)')
        try:
            rows[joint] = row_from_values(joint, body.get('sensors', []),
                                          body.get('weights', []), body.get('offset_rad', 0.0))
        except GloveError as err:
            item = str(err).split(':', 1)[0]
            raise doc.error((*row_key, item), str(err).split(': ', 1)[-1]) from err
    return rows


@dataclass(frozen=True, eq=False)
class JointLimits:
    """Per-joint position limits [rad] that every reference is clamped into."""

    joint_names: tuple[str, ...]
    lower_rad: NDArray[np.float64]
    upper_rad: NDArray[np.float64]

    def __post_init__(self) -> None:
        size = len(self.joint_names)
        if self.lower_rad.shape != (size,) or self.upper_rad.shape != (size,):
            msg = 'joint_limits: need one lower and one upper limit per joint'
            raise GloveError(msg)
        if not (np.all(np.isfinite(self.lower_rad)) and np.all(np.isfinite(self.upper_rad))
                and np.all(self.lower_rad < self.upper_rad)):
            msg = 'joint_limits: need finite lower < upper for every joint'
            raise GloveError(msg)
        self.lower_rad.setflags(write=False)
        self.upper_rad.setflags(write=False)

    def clamp(self, positions_rad: NDArray[np.float64]) -> NDArray[np.float64]:
        """Positions clamped into the limits (a new array)."""
        return np.clip(positions_rad, self.lower_rad, self.upper_rad)

    @classmethod
    def from_degrees(
        cls,
        by_kind_deg: Mapping[str, Sequence[float]],
        *,
        margin_deg: float = 0.0,
        joint_names: Sequence[str] = JOINT_NAMES,
    ) -> JointLimits:
        """Limits from ``{'abd': (lo, hi), 'mcp': ..., 'pip': ...}`` in degrees, shrunk by
        ``margin_deg`` on both sides so references stay off the hard stops.

        Raises:
            GloveError: a kind is missing, a pair is malformed, or the margin eats the range.
        """
        if not math.isfinite(margin_deg) or margin_deg < 0.0:
            msg = f'joint_limits.margin_deg: must be >= 0 (got {margin_deg})'
            raise GloveError(msg)
        lower: list[float] = []
        upper: list[float] = []
        for joint in joint_names:
            kind = joint_kind(joint.split('_', 1)[1] if joint.startswith('hand') else joint)
            pair = by_kind_deg.get(kind)
            if pair is None or len(pair) != 2:
                msg = f'joint_limits.{kind}_deg: must be [lower, upper] in degrees'
                raise GloveError(msg)
            lo, hi = float(pair[0]) + margin_deg, float(pair[1]) - margin_deg
            if not (math.isfinite(lo) and math.isfinite(hi) and lo < hi):
                msg = (f'joint_limits.{kind}_deg: [{pair[0]}, {pair[1]}] with margin '
                       f'{margin_deg} deg leaves no range (need finite lower < upper)')
                raise GloveError(msg)
            lower.append(math.radians(lo))
            upper.append(math.radians(hi))
        return cls(joint_names=tuple(joint_names), lower_rad=np.array(lower),
                   upper_rad=np.array(upper))
